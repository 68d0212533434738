# Stage 6 of gr_jax_base: the shipped stage-3 network trained on for more optimisation steps
# (stage 5 found the recipe short of steps, not of capacity) on 960 randomised rooms (320 new)
# plus the 48 train-split rooms, at stage 2's peak learning rate. Validated every 250 steps;
# the best val step (raw + median-scaled AbsRel) is exported.
# Shipped as gr_jax_base: best val step 5000 (raw / median-scaled AbsRel 0.211 / 0.120 against
# stage 3's 0.227 / 0.134); 8000 steps in 53 min (0.4 s a step on a quiet 2-core machine). The
# run was started with steps 3000 and resumed at step 200 with --steps 8000 (the schedule
# stretched just after its 100-step warm-up).
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s6 \
#       --config experiments/pretrain/gr_jax_base_stage6.yaml --init-from gr_jax_base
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
steps: 8000
batch_size: 8
lr: 3.0e-4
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
train_sequences: 960  # randomised rooms (0-639 as stage 3, 320 new)
train_frames: 16  # views per randomised room
mixed_split_frames: 80  # frames per train-split room
val_stride: 5
test_stride: 5
seed: 6
val_every: 250
select_best: true
checkpoint_every: 100
