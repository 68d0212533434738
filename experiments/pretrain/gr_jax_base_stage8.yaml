# Stage 8 of gr_jax_base: the cosine tail stage 7 did not reach. Stage 7's run (30000 steps
# planned) was cut at step ~20000 with its state lost with the machine; its best val step 17000
# shipped. Its averaged val was flat from step 15000 at lr ~1e-4, so this stage starts from the
# shipped network at 1e-4 and anneals to 3e-6 over 10000 steps, on 1600 randomised rooms (320
# new) plus the 48 train-split rooms; best val step exported, as stage 7.
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s8 \
#       --config experiments/pretrain/gr_jax_base_stage8.yaml --init-from gr_jax_base
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s8 --resume
# Status (2026-12-23): not yet run to the end. Started from the shipped stage-7 network, it
# validated at step 500 at mean raw / median-scaled AbsRel 0.183 / 0.113 on the six val
# sequences (stage 7 shipped at 0.170 / 0.106: the restart at 1e-4 first moves away), and was
# killed for memory at step 644 (19.4 GB resident beside four SLAM processes on a 24 GB
# machine; `load_frames` held the frames twice while stacking them, now once: ~10 GB of
# frames). Rendering the 1600 rooms took 38 minutes; run it alone, at 0.4-1.4 s a step it
# needs 1.2-4 hours, more than is left of a session once rendered.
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
steps: 10000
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
