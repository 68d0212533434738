"""Synthetic BA problems: a ring of cameras looking at a point cloud, noisy pixels, perturbed
initialisation (host-side numpy, for tests and benchmarks)."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

WIDTH, HEIGHT = 640, 480
K_DEFAULT = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class SyntheticBA:
    """Ground truth, initialisation and observations of a generated problem (float64)."""

    T_wc_gt: np.ndarray  # [C, 4, 4]
    points_gt: np.ndarray  # [P, 3]
    T_wc_init: np.ndarray  # [C, 4, 4]
    points_init: np.ndarray  # [P, 3]
    cam_idx: np.ndarray  # [O]
    pt_idx: np.ndarray  # [O]
    uv: np.ndarray  # [O, 2] noisy observed pixels
    depth: np.ndarray  # [O] ground-truth z-depth of each observation
    K: np.ndarray  # [3, 3]
    fixed_cam: np.ndarray  # [C] bool


def look_at(position: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_wc of an OpenCV camera at position with its z axis towards target."""
    z = target - position
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = position
    return T


def project_np(T_wc: np.ndarray, X: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points X [N, 3] into the camera T_wc [4, 4] -> (uv [N, 2], z [N])."""
    p = (X - T_wc[:3, 3]) @ T_wc[:3, :3]
    z = p[:, 2]
    uv = p[:, :2] / np.where(z > 1e-9, z, 1.0)[:, None] * K[[0, 1], [0, 1]] + K[:2, 2]
    return uv, z


def make_synthetic(num_cams: int, num_points: int, obs_per_point: int = 6, noise_px: float = 1.0,
                   rot_sigma: float = 0.02, trans_sigma: float = 0.1, point_sigma: float = 0.1,
                   num_fixed: int = 2, radius: float = 6.0, cloud: float = 2.0,
                   seed: int = 0) -> SyntheticBA:
    """Cameras on a wobbly ring of `radius` around a Gaussian cloud of points (std `cloud`/2).

    Each point is seen by `obs_per_point` random cameras among those that see it inside the
    image (0 = all of them), and by at least two; the first num_fixed cameras keep their true
    pose (the gauge).
    """
    rng = np.random.default_rng(seed)
    K = K_DEFAULT.copy()
    ang = np.linspace(0.0, 2 * np.pi, num_cams, endpoint=False) + rng.normal(0, 0.05, num_cams)
    height = rng.normal(0.0, 0.5, num_cams)
    r = radius * (1.0 + rng.normal(0, 0.05, num_cams))
    T_gt = np.stack([look_at(np.array([r[i] * np.cos(a), r[i] * np.sin(a), height[i]]),
                             rng.normal(0, 0.3, 3)) for i, a in enumerate(ang)])
    X = rng.normal(0.0, cloud / 2, (2 * num_points, 3))
    uv_all, z_all = zip(*(project_np(T, X, K) for T in T_gt), strict=True)
    uv_all, z_all = np.stack(uv_all, 1), np.stack(z_all, 1)  # [P, C, ...]
    inside = ((z_all > 0.5) & (uv_all[..., 0] >= 0) & (uv_all[..., 0] <= WIDTH - 1)
              & (uv_all[..., 1] >= 0) & (uv_all[..., 1] <= HEIGHT - 1))
    keep = np.flatnonzero(inside.sum(1) >= 2)[:num_points]  # points seen at least twice
    X, uv_all, z_all, inside = X[keep], uv_all[keep], z_all[keep], inside[keep]
    keys = np.where(inside, rng.random(inside.shape), np.inf)
    n = num_cams if obs_per_point <= 0 else min(obs_per_point, num_cams)
    chosen = np.argsort(keys, axis=1)[:, :n]
    take = np.take_along_axis(inside, chosen, 1)
    pt_idx, slot = np.nonzero(take)
    cam_idx = chosen[pt_idx, slot]
    order = np.lexsort((pt_idx, cam_idx))
    cam_idx, pt_idx = cam_idx[order], pt_idx[order]
    uv = uv_all[pt_idx, cam_idx] + rng.normal(0.0, noise_px, (pt_idx.size, 2))
    depth = z_all[pt_idx, cam_idx]

    fixed = np.arange(num_cams) < num_fixed
    T_init = T_gt.copy()
    for i in np.flatnonzero(~fixed):
        T_init[i, :3, :3] = T_gt[i, :3, :3] @ Rotation.from_rotvec(
            rng.normal(0, rot_sigma, 3)).as_matrix()
        T_init[i, :3, 3] += rng.normal(0, trans_sigma, 3)
    X_init = X + rng.normal(0, point_sigma, X.shape)
    return SyntheticBA(T_gt, X, T_init, X_init, cam_idx.astype(np.int32),
                       pt_idx.astype(np.int32), uv, depth, K, fixed)
