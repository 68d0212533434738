# Stage 2 of gr_jax/assets/models/gr_jax_base: the stage-1 network (gr_jax_base.yaml, 7500 steps
# on 160 domain-randomised rooms) fine-tuned on a mix of 320 randomised rooms x 16 views and
# the 48 rooms of the synthetic train split x 80 frames (its own rendering style and motions).
# Stage 1 alone plateaued at val median-scaled AbsRel 0.15 while its train loss kept falling:
# too few rooms for its size.
#   python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_ft \
#       --config experiments/pretrain/gr_jax_base_finetune.yaml \
#       --init-from /work/runs/pretrain_base/gr_jax_base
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
steps: 3000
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
train_sequences: 320  # randomised rooms
train_frames: 16  # views per randomised room
mixed_split_frames: 80  # frames per train-split room
val_stride: 5
test_stride: 5
seed: 1
checkpoint_every: 100
