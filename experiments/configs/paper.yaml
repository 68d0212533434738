# GeoRefine full loss (paper Eq. 7): photometric + smoothness + map-point + occlusion-aware
# (per-pixel min) depth consistency, paper weights. The refinement schedule is gr_jax's default
# (K* 6 / K 2, both groups trained); paper_schedule.yaml is the paper's (3 / 1, decoder frozen).
losses:
  weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2, consistency: 1.0e-1}
  consistency_reduce: min
