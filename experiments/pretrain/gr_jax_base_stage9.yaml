# Stage 9 of gr_jax_base: new rooms. Stage 8 (shipped) reached val raw / median-scaled AbsRel
# 0.166 / 0.103 on rooms 0-1599; the network fits one room to 0.017, so what it lacks is
# variety, not capacity. This stage trains the same network on 1600 randomised rooms no earlier
# stage saw (indices 1600-3199, `train_first`) plus the 48 train-split rooms, from the shipped
# stage-8 network at 1e-4 annealed to 3e-6 over 5000 steps; best val step exported. Its start
# is gr_jax/assets/models/gr_jax_base.* as of commit 67dc197 (`git show
# 67dc197:gr_jax/assets/models/gr_jax_base.msgpack`, and .json, into a folder, then
# --init-from that path's stem):
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s9 \
#       --config experiments/pretrain/gr_jax_base_stage9.yaml --init-from STAGE8/gr_jax_base
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s9 --resume
# Status (2026-12-24): finished (5000 steps, 8.3 ks of training wall time under other work),
# not shipped: it never beat stage 8 on val. Raw / median-scaled AbsRel every 500 steps, 500
# to 5000: 0.178 / 0.106, 0.171 / 0.109, 0.174 / 0.107, 0.175 / 0.105, 0.170 / 0.105, 0.172 /
# 0.103, 0.173 / 0.105, 0.175 / 0.105, 0.175 / 0.105, 0.174 / 0.105 (stage 8 shipped at 0.166 /
# 0.103; stage 9's best step by the select_best rule, raw + median-scaled, is 2500 at 0.275
# against stage 8's 0.269). 1600 new randomised rooms did not help the val rooms. Likely why
# (not tested): the 48 train-split rooms, whose styles val shares, are 48 of ~1650 rooms here,
# and val/mav's raw AbsRel rose as the learning rate fell (0.251 at step 500, 0.288 at 5000).
net:
  arch: resnet_convex
  height: 192
  width: 256
  stem_width: 16
  stage_widths: [32, 64, 96, 128]
  stage_blocks: [1, 2, 2, 1]
  decoder_widths: [24, 48, 64, 96]
  guide_width: 32
  norm_groups: 8
  min_depth: 0.1
  max_depth: 20.0
  init_depth: 2.5
augment:
  brightness: 0.2
  contrast: 0.2
  saturation: 0.2
  gamma: 0.2
  noise: 0.02
  flip_prob: 0.5
  grayscale: 0.25
steps: 5000
batch_size: 8
lr: 1.0e-4
end_lr_ratio: 0.03
warmup_steps: 200
weight_decay: 1.0e-4
grad_clip: 1.0
silog_weight: 1.0
l1_log_weight: 1.0
grad_weight: 1.0
silog_lambda: 0.85
grad_scales: 4
train_data: mixed
train_sequences: 1600  # randomised rooms 1600-3199, all new
train_first: 1600
train_frames: 16  # views per randomised room
mixed_split_frames: 80  # frames per train-split room
val_stride: 5
test_stride: 5
seed: 9
val_every: 500
select_best: true
ema_decay: 0.999
checkpoint_every: 100
