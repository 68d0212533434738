"""Pinhole camera: intrinsics pytree, projection, back-projection, pixel grid, rescaling.

Conventions (docs/design.md): OpenCV camera frame (x right, y down, z forward); pixel (u, v) =
(column, row) with the centre of pixel (0, 0) at (0, 0).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax._checks import check_trailing

EPS_DEPTH = 1e-6


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics; fx, fy, cx, cy are (possibly batched) arrays, width/height static."""

    fx: jax.Array
    fy: jax.Array
    cx: jax.Array
    cy: jax.Array
    width: int = dataclasses.field(metadata=dict(static=True))
    height: int = dataclasses.field(metadata=dict(static=True))

    @classmethod
    def create(cls, fx, fy, cx, cy, width: int, height: int) -> Intrinsics:
        f = lambda v: jnp.asarray(v, jnp.float32)
        return cls(f(fx), f(fy), f(cx), f(cy), int(width), int(height))

    @classmethod
    def from_matrix(cls, K, width: int, height: int) -> Intrinsics:
        """From a [..., 3, 3] matrix."""
        check_trailing("K", K, (3, 3))
        K = jnp.asarray(K, jnp.float32)
        return cls(K[..., 0, 0], K[..., 1, 1], K[..., 0, 2], K[..., 1, 2], int(width), int(height))

    @property
    def K(self) -> jax.Array:
        """[..., 3, 3] calibration matrix."""
        z = jnp.zeros_like(self.fx)
        o = jnp.ones_like(self.fx)
        rows = [
            jnp.stack([self.fx, z, self.cx], -1),
            jnp.stack([z, self.fy, self.cy], -1),
            jnp.stack([z, z, o], -1),
        ]
        return jnp.stack(rows, -2)

    @property
    def K_inv(self) -> jax.Array:
        """[..., 3, 3] closed-form inverse of K."""
        z = jnp.zeros_like(self.fx)
        o = jnp.ones_like(self.fx)
        rows = [
            jnp.stack([1.0 / self.fx, z, -self.cx / self.fx], -1),
            jnp.stack([z, 1.0 / self.fy, -self.cy / self.fy], -1),
            jnp.stack([z, z, o], -1),
        ]
        return jnp.stack(rows, -2)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return (self.width, self.height)


def rescale(intr: Intrinsics, new_size: tuple[int, int]) -> Intrinsics:
    """Intrinsics for the image resized to new_size = (width, height).

    fx' = fx * W'/W and cx' = (cx + 0.5) * W'/W - 0.5 (pixel centres at integer coordinates).
    """
    w2, h2 = int(new_size[0]), int(new_size[1])
    sx = w2 / intr.width
    sy = h2 / intr.height
    return Intrinsics(
        intr.fx * sx, intr.fy * sy, (intr.cx + 0.5) * sx - 0.5, (intr.cy + 0.5) * sy - 0.5, w2, h2
    )


def pixel_grid(height: int, width: int, dtype=jnp.float32) -> jax.Array:
    """[H, W, 2] grid of (u, v) pixel coordinates."""
    v, u = jnp.meshgrid(jnp.arange(height, dtype=dtype), jnp.arange(width, dtype=dtype),
                        indexing="ij")
    return jnp.stack([u, v], axis=-1)


def _as_K(K) -> jax.Array:
    if isinstance(K, Intrinsics):
        return K.K
    check_trailing("K", K, (3, 3))
    return jnp.asarray(K)


def project(points: jax.Array, K) -> tuple[jax.Array, jax.Array]:
    """Camera points [..., 3] -> (pixels [..., 2], depth [...]).

    Points at or behind the camera get a safe divisor (no NaN, no inf gradient); callers mask
    them with `depth > 0`. K: Intrinsics or [3, 3] (broadcast against the batch of points).
    """
    check_trailing("points", points, (3,))
    K = _as_K(K)
    z = points[..., 2]
    z_safe = jnp.where(z > EPS_DEPTH, z, 1.0)
    xn = points[..., 0] / z_safe
    yn = points[..., 1] / z_safe
    fx, fy = K[..., 0, 0], K[..., 1, 1]
    cx, cy = K[..., 0, 2], K[..., 1, 2]
    extra = points.ndim - 1 - (K.ndim - 2)
    if K.ndim > 2 and extra > 0:
        fx, fy, cx, cy = (a.reshape(a.shape + (1,) * extra) for a in (fx, fy, cx, cy))
    uv = jnp.stack([fx * xn + cx, fy * yn + cy], axis=-1)
    return uv, z


def backproject(depth: jax.Array, K) -> jax.Array:
    """Depth [..., H, W] -> camera points [..., H, W, 3] at every pixel centre."""
    K_mat = _as_K(K)
    H, W = depth.shape[-2:]
    grid = pixel_grid(H, W, depth.dtype)
    fx, fy = K_mat[..., 0, 0], K_mat[..., 1, 1]
    cx, cy = K_mat[..., 0, 2], K_mat[..., 1, 2]
    if K_mat.ndim > 2:
        fx, fy, cx, cy = (a[..., None, None] for a in (fx, fy, cx, cy))
    x = (grid[..., 0] - cx) / fx * depth
    y = (grid[..., 1] - cy) / fy * depth
    return jnp.stack([x, y, depth], axis=-1)


def intrinsics_numpy(intr: Intrinsics) -> np.ndarray:
    """3x3 float64 numpy K, for OpenCV and other host code."""
    return np.asarray(intr.K, np.float64)
