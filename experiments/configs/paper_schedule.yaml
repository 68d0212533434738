# The paper's refinement schedule for DPT (Sec. 4.1): K* = 3 keyframe steps, K = 1 per-frame step,
# decoder frozen, with the paper's full loss. gr_jax's defaults (6 / 2 steps, both groups trained,
# lr 3e-4) are tuned for gr_jax_base on val (experiments/results/refine_oracle_val_s14.md).
losses:
  weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2, consistency: 1.0e-1}
  consistency_reduce: min
refine:
  keyframe_steps: 3
  frame_steps: 1
  freeze: [decoder]
