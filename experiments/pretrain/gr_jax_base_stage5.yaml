# Stage 5 of gr_jax_base: the shipped stage-3 network grown deeper at low resolution
# (stage_blocks 1-2-2-1 -> 1-3-6-3, 1.09M -> 2.42M parameters; the new blocks start as
# identities, so step 0 is the stage-3 model) and trained on 800 randomised rooms plus the 48
# train-split rooms. Why: stage 3 fits its own training rooms poorly (median-scaled AbsRel
# 0.065-0.178 on six train-split rooms it trained on), so the network, not the data, is short;
# blocks at 1/16 and 1/32 add capacity and context for little compute (a step costs ~1.25x).
# Validated every 250 steps; the best val step (raw + median-scaled AbsRel) is exported.
# Not shipped: run resumed with --steps 2500 (of 4000; 62 min of training on the shared
# machine). Best val at step 1500: raw / median-scaled AbsRel 0.222 / 0.133 against stage 3's
# 0.227 / 0.134, inside the step-to-step noise of the val curve (sum 0.358-0.419 over steps
# 750-2500). Nor did it fit its own training rooms better (median-scaled AbsRel on train
# room_003 / 005 / 009: 0.192 / 0.087 / 0.081 against stage 3's 0.178 / 0.075 / 0.080): at ~1
# epoch per stage the recipe is short of optimisation steps, not of capacity.
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s5 \
#       --config experiments/pretrain/gr_jax_base_stage5.yaml --init-from gr_jax_base
net:
  arch: resnet_convex
  height: 192
  width: 256
  stem_width: 16
  stage_widths: [32, 64, 96, 128]
  stage_blocks: [1, 3, 6, 3]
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
steps: 4000
batch_size: 8
lr: 2.0e-4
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
train_sequences: 800
train_frames: 16
mixed_split_frames: 80
val_every: 250
select_best: true
val_stride: 5
test_stride: 5
seed: 5
checkpoint_every: 100
