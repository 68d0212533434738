# The recipe of the shipped gr_jax/assets/models/gr_jax_small (equal to PretrainConfig defaults):
#   gr-jax pretrain --out out/pretrain_small --config experiments/pretrain/gr_jax_small.yaml
# then copy out/pretrain_small/gr_jax_small.{msgpack,json} to gr_jax/assets/models/.
net:
  height: 96
  width: 128
  encoder_widths: [24, 32, 48, 64, 96]
  blocks_per_stage: 1
  decoder_widths: [16, 24, 32, 48, 64]
  norm_groups: 8
  min_depth: 0.1
  max_depth: 10.0
  init_depth: 2.0
steps: 3000
batch_size: 8
lr: 1.0e-3
end_lr_ratio: 0.02
warmup_steps: 200
weight_decay: 1.0e-4
train_sequences: 0  # all 48 rooms of the train split
train_frames: 80
val_stride: 5
test_stride: 5
seed: 0
checkpoint_every: 250
