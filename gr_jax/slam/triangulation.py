"""Two-view geometry kernels: linear triangulation, parallax, reprojection checks.

Pure numpy over batches; a camera is given as T_cw [4, 4] (world -> camera) and K [3, 3].
"""

from __future__ import annotations

import numpy as np


def triangulate(T1_cw: np.ndarray, T2_cw: np.ndarray, K: np.ndarray, uv1: np.ndarray,
                uv2: np.ndarray) -> np.ndarray:
    """DLT triangulation of N pixel pairs uv1, uv2 [N, 2] -> world points [N, 3] (NaN if at
    infinity); cameras T_cw [4, 4]."""
    P1, P2 = K @ T1_cw[:3], K @ T2_cw[:3]
    A = np.stack([uv1[:, :1] * P1[2] - P1[0], uv1[:, 1:] * P1[2] - P1[1],
                  uv2[:, :1] * P2[2] - P2[0], uv2[:, 1:] * P2[2] - P2[1]], 1)  # [N, 4, 4]
    if len(A) == 0:
        return np.zeros((0, 3))
    X = np.linalg.svd(A)[2][:, -1]
    w = X[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = X[:, :3] / w[:, None]
    out[np.abs(w) < 1e-12] = np.nan
    return out


def reprojection_sq(T_cw: np.ndarray, K: np.ndarray, X: np.ndarray, uv: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(squared pixel error [N], camera depth [N]) of world points X [N, 3] observed at uv."""
    p = X @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = p[:, 2]
    zs = np.where(np.abs(z) > 1e-12, z, 1e-12)
    u = K[0, 0] * p[:, 0] / zs + K[0, 2]
    v = K[1, 1] * p[:, 1] / zs + K[1, 2]
    return (u - uv[:, 0]) ** 2 + (v - uv[:, 1]) ** 2, z


def parallax_cos(T1_cw: np.ndarray, T2_cw: np.ndarray, X: np.ndarray) -> np.ndarray:
    """[N] cosine of the angle at each point between the rays to the two camera centres."""
    c1 = -T1_cw[:3, :3].T @ T1_cw[:3, 3]
    c2 = -T2_cw[:3, :3].T @ T2_cw[:3, 3]
    a, b = X - c1, X - c2
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    return np.sum(a * b, 1) / np.maximum(den, 1e-12)


def checked_points(T1_cw, T2_cw, K, uv1, uv2, max_sq_err: float, sigma2_1=1.0, sigma2_2=1.0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate and keep points that are finite, in front of both cameras and reproject
    within max_sq_err x sigma^2 in each -> (X [N, 3], good [N], parallax cos [N])."""
    X = triangulate(T1_cw, T2_cw, K, uv1, uv2)
    finite = np.all(np.isfinite(X), 1)
    Xs = np.where(finite[:, None], X, 0.0)
    e1, z1 = reprojection_sq(T1_cw, K, Xs, uv1)
    e2, z2 = reprojection_sq(T2_cw, K, Xs, uv2)
    cos = parallax_cos(T1_cw, T2_cw, Xs)
    good = finite & (z1 > 0) & (z2 > 0) & (e1 <= max_sq_err * sigma2_1) \
        & (e2 <= max_sq_err * sigma2_2)
    return Xs, good, cos
