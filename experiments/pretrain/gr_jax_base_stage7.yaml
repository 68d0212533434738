# Stage 7 of gr_jax_base: a long run from the shipped stage-6 network (stage 6 gained on val
# with more steps; a fit check showed the network fits one room to 0.017 median-scaled AbsRel,
# so it is short of generalisation, i.e. steps and rooms), on 1280 randomised rooms (320 new)
# plus the 48 train-split rooms. 30000 steps are about 3.5 hours at 0.4 s a step: the run is
# meant to be resumed across sessions. Validated every 500 steps; the best val step is exported.
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s7 \
#       --config experiments/pretrain/gr_jax_base_stage7.yaml --init-from gr_jax_base
#   nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base_s7 --resume
# Weight averaging (ema_decay 0.999) was added on resume at step 1000 (then the --ema-decay flag;
# now --set ema_decay=0.999):
# the live weights' val AbsRel moved 0.21-0.36 from one evaluation to the next in stage 6, so
# picking the best of them was part luck; the average is what is validated, selected and
# exported. Grey images (augment.grayscale 0.25) were added on resume at step 3900 (--set
# augment.grayscale=0.25): on grey-converted val/mav frames stage 6's raw AbsRel was 0.382
# against 0.219 on colour (median-scaled 0.149 / 0.119; /tmp check), and EuRoC's cameras are
# monochrome. Both are set below, so a fresh run from this recipe has them from step 0: it is the
# recipe to go on with, not a replay of stage 7's first 3900 steps.
# From step 15000 (resumed 2026-12-22) the run validates on the six-sequence val split (it was
# val/mav alone); the best step then, 17000, shipped as gr_jax_base at step 19300.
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
steps: 30000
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
train_sequences: 1280  # randomised rooms (0-959 as stage 6, 320 new)
train_frames: 16  # views per randomised room
mixed_split_frames: 80  # frames per train-split room
val_stride: 5
test_stride: 5
seed: 7
val_every: 500
select_best: true
ema_decay: 0.999
checkpoint_every: 100
