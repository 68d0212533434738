"""gr_jax: GeoRefine (self-supervised online depth refinement for dense mapping) in JAX."""

__version__ = "0.1.0"
