"""Differentiable geometry core: poses, cameras, warping, images, alignment."""

from gr_jax.geometry.align import apply_sim3, ls_scale, median_scale, sim3_matrix, umeyama
from gr_jax.geometry.camera import Intrinsics, backproject, pixel_grid, project, rescale
from gr_jax.geometry.image import dssim, image_gradients, resize, rgb_to_gray, ssim
from gr_jax.geometry.poses import (
    invert,
    matrix_from_se3,
    matrix_from_tum,
    relative_pose,
    se3_from_matrix,
    transform_points,
    tum_from_matrix,
)
from gr_jax.geometry.warp import (
    bilinear_sample,
    inverse_warp,
    project_points,
    safe_depth,
    transform_depth,
    valid_depth,
)

__all__ = [
    "Intrinsics", "apply_sim3", "backproject", "bilinear_sample", "dssim", "image_gradients",
    "inverse_warp", "invert", "ls_scale", "matrix_from_se3", "matrix_from_tum", "median_scale",
    "pixel_grid", "project", "project_points", "relative_pose", "resize", "rescale",
    "rgb_to_gray", "safe_depth", "se3_from_matrix", "sim3_matrix", "ssim", "transform_depth",
    "transform_points", "tum_from_matrix", "umeyama", "valid_depth",
]
