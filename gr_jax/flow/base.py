"""The flow-estimator protocol, bilinear flow lookup and the forward-backward consistency check.

Flow F [H, W, 2] maps pixel (u, v) of `prev` to (u, v) + F[v, u] in `cur` (pixel-centre
convention of DESIGN.md). A flow is reliable where following it forward and then the backward
flow from the landing point returns within `max_error` pixels of the start.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import cv2
import numpy as np


@runtime_checkable
class FlowEstimator(Protocol):
    """Anything with `flow(prev, cur) -> [H, W, 2] float32`; prev, cur: [H, W] uint8 gray."""

    def flow(self, prev: np.ndarray, cur: np.ndarray) -> np.ndarray: ...


def sample_flow(F: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of F [H, W, 2] at uv [N, 2] (clamped to the image) -> [N, 2]."""
    uv = np.asarray(uv, np.float32).reshape(-1, 1, 2)
    if uv.shape[0] == 0:
        return np.zeros((0, 2), np.float32)
    out = cv2.remap(F, uv[..., 0], uv[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, 2)


def forward_backward_mask(F_fwd: np.ndarray, F_bwd: np.ndarray, max_error: float = 1.0
                          ) -> np.ndarray:
    """[H, W] bool: |F_fwd(p) + F_bwd(p + F_fwd(p))| <= max_error and p + F_fwd(p) in the image."""
    H, W = F_fwd.shape[:2]
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    mu, mv = u + F_fwd[..., 0], v + F_fwd[..., 1]
    back = cv2.remap(F_bwd, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=(1e6, 1e6))
    err = np.linalg.norm(F_fwd + back, axis=-1)
    inside = (mu >= 0) & (mu <= W - 1) & (mv >= 0) & (mv <= H - 1)
    return inside & (err <= max_error) & np.isfinite(err)


def checked_flow(est: FlowEstimator, prev: np.ndarray, cur: np.ndarray, max_error: float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(F [H, W, 2] prev -> cur, reliable [H, W] bool) from a forward and a backward flow."""
    fwd = np.asarray(est.flow(prev, cur), np.float32)
    bwd = np.asarray(est.flow(cur, prev), np.float32)
    if fwd.shape != prev.shape + (2,) or bwd.shape != fwd.shape:
        raise ValueError(f"flow: expected shape {prev.shape + (2,)}, got {fwd.shape}/{bwd.shape}")
    return fwd, forward_backward_mask(fwd, bwd, max_error)
