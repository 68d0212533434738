# GeoRefine full loss (paper Eq. 7): photometric + smoothness + map-point + occlusion-aware
# (per-pixel min) depth consistency, paper weights.
losses:
  weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2, consistency: 1.0e-1}
  consistency_reduce: min
