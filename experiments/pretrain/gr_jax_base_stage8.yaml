# Stage 8 of gr_jax_base: the cosine tail stage 7 did not reach. Stage 7's run (30000 steps
# planned) was cut at step ~20000 with its state lost with the machine; its best val step 17000
# shipped. Its averaged val was flat from step 15000 at lr ~1e-4, so this stage starts from the
# shipped network at 1e-4 and anneals to 3e-6 over 5000 steps (10000 planned, see Status), on
# 1600 randomised rooms (320 new) plus the 48 train-split rooms; best val step exported, as
# stage 7. Its start is the stage-7 network, gr_jax/assets/models/gr_jax_base.* before this
# stage shipped (`git show 22521c8:gr_jax/assets/models/gr_jax_base.msgpack`, and .json, into
# a folder, then --init-from that path's stem):
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s8 \
#       --config experiments/pretrain/gr_jax_base_stage8.yaml --init-from STAGE7/gr_jax_base
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s8 --resume
# Status (2026-12-24): shipped as gr_jax_base. Started from the shipped stage-7 network, it
# validated at step 500 at mean raw / median-scaled AbsRel 0.183 / 0.113 on the six val
# sequences (stage 7 shipped at 0.170 / 0.106: the restart at 1e-4 first moves away) and was
# killed for memory at step 644 (19.7 GB resident: 10 GB of frames and 8.4 GB of C heap that
# `load_frames` had freed but the allocator kept; frames now load through memory maps, and
# the same 1648 rooms peak at 10.2 GB). Resumed at step 600 with --steps 5000 (the cosine
# stretched over 5000 steps), once more at step 1900 after a second kill; 63 min of steps on
# this 2-core machine. Val (every 500 steps) reached 0.167 / 0.103 at step 4500, the step
# exported. Against stage 7 (`experiments/compare_depth_models.py`): val raw / median-scaled
# / edge AbsRel means 0.169 / 0.106 / 0.166 -> 0.166 / 0.103 / 0.163; test 0.171 / 0.101 /
# 0.162 -> 0.173 / 0.098 / 0.158.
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
steps: 5000  # planned 10000; the shipped run took steps 0-600 on the 10000-step cosine, then 5000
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
train_sequences: 1600  # randomised rooms (0-1279 as stage 7, 320 new)
train_frames: 16  # views per randomised room
mixed_split_frames: 80  # frames per train-split room
val_stride: 5
test_stride: 5
seed: 8
val_every: 500
select_best: true
ema_decay: 0.999
checkpoint_every: 100
