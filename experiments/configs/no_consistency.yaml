# Ablation: photometric + smoothness + map-point, no depth consistency.
losses:
  weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2}
