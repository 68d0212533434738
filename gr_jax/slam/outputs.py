"""SLAM output in the form refinement reads: `RefineFrame` (files: `gr_jax.outputs`)."""

from __future__ import annotations

import numpy as np

from gr_jax.geometry.camera import Intrinsics, rescale
from gr_jax.refine.inputs import RefineFrame, network_image, pad_points, scale_uv
from gr_jax.slam.system import TrackingState, TrackResult


def refine_frame(result: TrackResult, index: int, timestamp: float, rgb: np.ndarray,
                 intrinsics: Intrinsics, size_hw: tuple[int, int], max_points: int = 512,
                 rng: np.random.Generator | None = None) -> RefineFrame:
    """One tracked frame as refinement's input: the image at network size (h, w), T_wc, and the
    frame's own filtered map points (pixels rescaled, depth in map units; monocular maps need
    scale alignment before metric use). tracking_ok is False unless the state is OK."""
    net = rescale(intrinsics, (size_hw[1], size_hw[0]))
    fp = result.frame_points
    uv = scale_uv(fp.uv.astype(np.float64), intrinsics, net)
    return RefineFrame(index, float(timestamp), network_image(rgb, size_hw),
                       np.asarray(result.T_wc, np.float32),
                       *pad_points(uv, fp.depth, max_points, rng),
                       tracking_ok=result.state == TrackingState.OK)
