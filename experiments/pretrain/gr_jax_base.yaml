# The recipe of gr_jax/assets/models/gr_jax_base: the ResNet + convex-upsampling network at
# 192x256 (gr_jax.models.base_network) on 160 domain-randomised rooms x 16 views
# (gr_jax.data.synthetic.randomize), SILog + L1 log-depth (metric) + 4-scale gradient matching.
#   start:  nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base
#   resume: nice -n 19 python experiments/pretrain/train_base.py --out /work/runs/pretrain_base --resume
#      or:  gr-jax pretrain --out /work/runs/pretrain_base --resume --name gr_jax_base
# (--steps N on resume stretches the cosine schedule to N steps.) Export the latest checkpoint
# of a run in progress: python experiments/pretrain/export_checkpoint.py /work/runs/pretrain_base
# (a finished run writes OUT/gr_jax_base.{msgpack,json} itself).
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
lr: 1.0e-3
end_lr_ratio: 0.02
warmup_steps: 300
weight_decay: 1.0e-4
grad_clip: 1.0
silog_weight: 1.0
l1_log_weight: 1.0
grad_weight: 1.0
silog_lambda: 0.85
grad_scales: 4
train_data: randomized
train_sequences: 160  # rooms
train_frames: 16  # views per room
val_stride: 5
test_stride: 5
seed: 0
checkpoint_every: 100
