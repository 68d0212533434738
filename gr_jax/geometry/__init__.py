"""Differentiable geometry core: poses, cameras, warping, images, alignment."""

from gr_jax.geometry.camera import (
    Intrinsics,
    backproject,
    pixel_grid,
    project,
    rescale,
)
from gr_jax.geometry.poses import (
    invert,
    matrix_from_se3,
    matrix_from_tum,
    relative_pose,
    se3_from_matrix,
    transform_points,
    tum_from_matrix,
)

__all__ = [
    "Intrinsics",
    "backproject",
    "pixel_grid",
    "project",
    "rescale",
    "invert",
    "matrix_from_se3",
    "matrix_from_tum",
    "relative_pose",
    "se3_from_matrix",
    "transform_points",
    "tum_from_matrix",
]
