# Stage 10 of gr_jax_base: the train-split rooms weighted up. Stage 9 (1600 new randomised
# rooms) never beat stage 8 on val, and val/mav's raw error rose as it trained: more
# randomised variety moved the network away from the styles val shares with the 48 train-split
# rooms. This stage fine-tunes the shipped stage-8 network gently (3e-5 annealed to 9e-7 over
# 1200 steps, what fits one session) on stage 8's rooms 0-1599 with the split rooms at 240
# frames each instead of 80 (11520 of 37120 training frames, 31 %, against 13 % before); best
# val step exported. Its
# start is gr_jax/assets/models/gr_jax_base.* as of commit 8195b8d (`git show
# 8195b8d:gr_jax/assets/models/gr_jax_base.msgpack`, and .json, into a folder, then
# --init-from that path's stem):
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s10 \
#       --config experiments/pretrain/gr_jax_base_stage10.yaml --init-from STAGE8/gr_jax_base
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s10 --resume
# Status (2026-12-24): shipped as gr_jax_base (session 12). 1200 steps in 14 min (a first
# start at 2500 steps was stopped before its first step, to fit the session; val every 300).
# Val raw / median-scaled AbsRel at steps 300 / 600 / 900 / 1200: 0.160 / 0.0996, 0.163 /
# 0.103, 0.160 / 0.100, 0.161 / 0.100 (stage 8: 0.166 / 0.103); step 300 exported. Against
# stage 8 (experiments/results/depth_model_compare_s8_s10.md), means over six sequences, raw /
# median-scaled / edge: val 0.166 / 0.103 / 0.163 -> 0.160 / 0.099 / 0.165, test (read after
# the pick) 0.173 / 0.098 / 0.158 -> 0.170 / 0.097 / 0.159.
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
steps: 1200
batch_size: 8
lr: 3.0e-5
end_lr_ratio: 0.03
warmup_steps: 100
weight_decay: 1.0e-4
grad_clip: 1.0
silog_weight: 1.0
l1_log_weight: 1.0
grad_weight: 1.0
silog_lambda: 0.85
grad_scales: 4
train_data: mixed
train_sequences: 1600  # randomised rooms 0-1599, as stage 8
train_first: 0
train_frames: 16  # views per randomised room
mixed_split_frames: 240  # frames per train-split room (80 in stages 6-9)
val_stride: 5
test_stride: 5
seed: 10
val_every: 300
select_best: true
ema_decay: 0.999
checkpoint_every: 100
