"""Self-supervised refinement losses (paper Eqs. 2-7) and their registry."""

from gr_jax.losses.consistency import consistency_errors, depth_consistency_loss
from gr_jax.losses.map_point import map_point_loss
from gr_jax.losses.photometric import photometric_error, photometric_loss, warped_errors
from gr_jax.losses.registry import (
    LOSSES,
    PAPER_WEIGHTS,
    LossConfig,
    LossInputs,
    register_loss,
    total_loss,
)
from gr_jax.losses.smoothness import smoothness_loss

__all__ = [
    "LOSSES", "PAPER_WEIGHTS", "LossConfig", "LossInputs", "consistency_errors",
    "depth_consistency_loss", "map_point_loss", "photometric_error", "photometric_loss",
    "register_loss", "smoothness_loss", "total_loss", "warped_errors",
]
