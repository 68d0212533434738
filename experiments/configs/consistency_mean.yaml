# Ablation: depth consistency averaged over the sources instead of the per-pixel minimum.
losses:
  weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2, consistency: 1.0e-1}
  consistency_reduce: mean
