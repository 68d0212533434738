"""What refinement is fed per frame: image, pose, map points; from SLAM, ground truth or files.

`RefineFrame` is the one input type. Producers:
- `oracle_frames`: ground-truth poses and sparse ground-truth depth with noise (the stand-in for
  filtered SLAM map points), for testing refinement before / without SLAM;
- `trajectory_frames`: an external TUM trajectory plus optional world map points (.npy [M, 3]);
- gr_jax's SLAM emits them directly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from gr_jax.config import OracleConfig
from gr_jax.data.sequence import Sequence
from gr_jax.data.tum import read_trajectory
from gr_jax.geometry.camera import Intrinsics, rescale
from gr_jax.geometry.image import resize


@dataclasses.dataclass
class RefineFrame:
    """One frame at network resolution: image [h, w, 3], T_wc [4, 4], padded map points
    (mp_uv [N, 2] pixels, mp_depth [N] metres in this camera, mp_mask [N])."""

    index: int
    timestamp: float
    image: np.ndarray
    T_wc: np.ndarray
    mp_uv: np.ndarray
    mp_depth: np.ndarray
    mp_mask: np.ndarray
    tracking_ok: bool = True


def pad_points(uv: np.ndarray, depth: np.ndarray, n: int, rng: np.random.Generator | None = None):
    """Keep at most n points (random subset) and pad to n: (uv [n, 2], depth [n], mask [n])."""
    if len(uv) > n:
        keep = (rng or np.random.default_rng(0)).choice(len(uv), n, replace=False)
        uv, depth = uv[keep], depth[keep]
    m = len(uv)
    out_uv = np.zeros((n, 2), np.float32)
    out_d = np.zeros(n, np.float32)
    out_uv[:m], out_d[:m] = uv, depth
    return out_uv, out_d, np.arange(n) < m


def _scale_uv(uv: np.ndarray, src: Intrinsics, dst: Intrinsics) -> np.ndarray:
    """Pixel coordinates between resolutions (pixel-centre convention of camera.rescale)."""
    s = np.array([dst.width / src.width, dst.height / src.height])
    return (uv + 0.5) * s - 0.5


def network_image(rgb: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Resize one RGB frame to the network's (h, w), as `DepthModel.predict` does."""
    h, w = size_hw
    if rgb.shape[:2] == (h, w):
        return np.asarray(rgb, np.float32)
    return np.asarray(resize(jnp.asarray(rgb, jnp.float32)[None], (w, h))[0][0])


def oracle_frames(seq: Sequence, size_hw: tuple[int, int], cfg: OracleConfig | None = None,
                  max_points: int = 512) -> Iterator[RefineFrame]:
    """Ground-truth poses + GT depth sampled at cfg.point_fraction of pixels with noise."""
    if seq.gt_poses is None:
        raise ValueError(f"{seq.name}: oracle mode needs ground-truth poses")
    cfg = cfg or OracleConfig()
    rng = np.random.default_rng(cfg.seed)
    net = rescale(seq.intrinsics, (size_hw[1], size_hw[0]))
    for i in range(len(seq)):
        f = seq[i]
        if f.depth is None:
            raise ValueError(f"{seq.name}: frame {i} has no ground-truth depth for oracle points")
        v, u = np.nonzero(np.isfinite(f.depth) & (f.depth > 0))
        n = int(round(cfg.point_fraction * f.depth.size))
        pick = rng.choice(len(u), min(n, len(u)), replace=False) if len(u) else np.zeros(0, int)
        d = f.depth[v[pick], u[pick]] * (1.0 + cfg.depth_noise * rng.standard_normal(len(pick)))
        uv = _scale_uv(np.stack([u[pick], v[pick]], -1).astype(np.float64), seq.intrinsics, net)
        ok = f.T_wc is not None and bool(np.isfinite(f.T_wc).all())
        T = f.T_wc.astype(np.float32) if ok else np.eye(4, dtype=np.float32)
        yield RefineFrame(i, f.timestamp, network_image(f.rgb, size_hw), T,
                          *pad_points(uv, d, max_points, rng), tracking_ok=ok)


def trajectory_frames(seq: Sequence, size_hw: tuple[int, int], trajectory: str | Path,
                      points: str | Path | None = None, max_points: int = 512,
                      max_time_diff: float = 0.02) -> Iterator[RefineFrame]:
    """Frames posed by an external trajectory; world map points (.npy [M, 3]) projected in."""
    t, T = read_trajectory(Path(trajectory))
    pts = None if points is None else np.load(points).astype(np.float64)
    if pts is not None and (pts.ndim != 2 or pts.shape[1] != 3):
        raise ValueError(f"points file {points}: expected [M, 3], got {pts.shape}")
    net = rescale(seq.intrinsics, (size_hw[1], size_hw[0]))
    K = np.asarray(net.K, np.float64)
    rng = np.random.default_rng(0)
    for i, ts in enumerate(seq.timestamps):
        j = int(np.argmin(np.abs(t - ts)))
        if abs(t[j] - ts) > max_time_diff:
            continue
        uv, d = np.zeros((0, 2)), np.zeros(0)
        if pts is not None:
            pc = (pts - T[j, :3, 3]) @ T[j, :3, :3]
            z = pc[:, 2]
            front = z > 1e-3
            uv = (pc[front, :2] / z[front, None]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
            inside = (uv[:, 0] >= 0) & (uv[:, 0] <= net.width - 1) & (uv[:, 1] >= 0) \
                & (uv[:, 1] <= net.height - 1)
            uv, d = uv[inside], z[front][inside]
        f = seq[i]
        yield RefineFrame(i, f.timestamp, network_image(f.rgb, size_hw), T[j].astype(np.float32),
                          *pad_points(uv, d, max_points, rng))
