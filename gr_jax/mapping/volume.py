"""TSDF volume pytrees: the block-sparse `TSDFVolume` and the dense reference `DenseTSDF`.

Voxel (i, j, k) (integer, global) has its centre at `origin + (i, j, k) * voxel_size`. The
block-sparse volume stores fixed-size blocks of `block_size^3` voxels in a pool of `capacity`
slots on device; block b covers global voxels `b * block_size + [0, block_size)`. Which slot
holds which block is the host-side `BlockMap` (blocks.py); on device each slot carries its
block coordinate and `num_blocks` counts the slots in use (slots `[0, num_blocks)`).
TSDF values are truncated signed distances divided by `truncation`, in [-1, 1], positive in
front of the surface; weight 0 marks a voxel never observed.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

Bounds = tuple[tuple[float, float, float], tuple[float, float, float]]

_static = dict(static=True)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TSDFVolume:
    """Block-sparse TSDF: a pool of blocks, each `block_size^3` voxels flattened x-major.

    tsdf, weight: [C, B^3]; colour: [C, B^3, 3] in [0, 1]; block_coords: [C, 3] int32;
    num_blocks: [] int32. Static: origin (x, y, z), voxel_size, truncation (metres),
    max_weight, depth_min/depth_max (metres), block_size, bounds (None = unbounded, else world
    (min, max)). Static origin keeps the host-side allocation free of device round trips.
    """

    tsdf: jax.Array
    weight: jax.Array
    colour: jax.Array
    block_coords: jax.Array
    num_blocks: jax.Array
    origin: tuple[float, float, float] = dataclasses.field(metadata=_static)
    voxel_size: float = dataclasses.field(metadata=_static)
    truncation: float = dataclasses.field(metadata=_static)
    max_weight: float = dataclasses.field(metadata=_static)
    depth_min: float = dataclasses.field(metadata=_static)
    depth_max: float = dataclasses.field(metadata=_static)
    block_size: int = dataclasses.field(metadata=_static)
    bounds: Bounds | None = dataclasses.field(default=None, metadata=_static)

    @property
    def capacity(self) -> int:
        """Number of block slots in the pool."""
        return int(self.tsdf.shape[0])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DenseTSDF:
    """Dense reference TSDF over a box: tsdf, weight [X, Y, Z]; colour [X, Y, Z, 3]."""

    tsdf: jax.Array
    weight: jax.Array
    colour: jax.Array
    origin: tuple[float, float, float] = dataclasses.field(metadata=_static)
    voxel_size: float = dataclasses.field(metadata=_static)
    truncation: float = dataclasses.field(metadata=_static)
    max_weight: float = dataclasses.field(metadata=_static)
    depth_min: float = dataclasses.field(metadata=_static)
    depth_max: float = dataclasses.field(metadata=_static)


def _check_params(voxel_size: float, truncation: float | None, max_weight: float,
                  depth_min: float, depth_max: float) -> float:
    if not voxel_size > 0:
        raise ValueError(f"voxel_size: must be > 0, got {voxel_size}")
    trunc = 3.0 * voxel_size if truncation is None else float(truncation)
    if not trunc > 0:
        raise ValueError(f"truncation: must be > 0, got {truncation}")
    if not max_weight > 0:
        raise ValueError(f"max_weight: must be > 0, got {max_weight}")
    if not 0 <= depth_min < depth_max:
        raise ValueError(f"depth_min/depth_max: need 0 <= min < max, got {depth_min}, {depth_max}")
    return trunc


def _as_origin(origin) -> tuple[float, float, float]:
    o = np.asarray(origin, np.float64)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError(f"origin: expected 3 finite numbers, got {origin}")
    return tuple(float(x) for x in o)


def _check_bounds(bounds) -> Bounds:
    lo, hi = (tuple(float(x) for x in np.asarray(b, np.float64).reshape(3)) for b in bounds)
    if not all(h > l for l, h in zip(lo, hi, strict=True)):
        raise ValueError(f"bounds: need max > min on every axis, got {lo}, {hi}")
    return lo, hi


def create_volume(voxel_size: float = 0.02, truncation: float | None = None, *,
                  capacity: int = 4096, block_size: int = 8, max_weight: float = 64.0,
                  depth_min: float = 0.1, depth_max: float = 10.0, origin=(0.0, 0.0, 0.0),
                  bounds=None) -> TSDFVolume:
    """Empty block-sparse volume; truncation defaults to 3 voxels; bounds optional (min, max)."""
    trunc = _check_params(voxel_size, truncation, max_weight, depth_min, depth_max)
    if capacity < 1 or block_size < 2:
        raise ValueError(f"capacity/block_size: need >= 1 / >= 2, got {capacity}, {block_size}")
    nv = block_size**3
    return TSDFVolume(
        tsdf=jnp.ones((capacity, nv), jnp.float32),
        weight=jnp.zeros((capacity, nv), jnp.float32),
        colour=jnp.zeros((capacity, nv, 3), jnp.float32),
        block_coords=jnp.zeros((capacity, 3), jnp.int32),
        num_blocks=jnp.zeros((), jnp.int32),
        origin=_as_origin(origin),
        voxel_size=float(voxel_size), truncation=trunc, max_weight=float(max_weight),
        depth_min=float(depth_min), depth_max=float(depth_max), block_size=int(block_size),
        bounds=None if bounds is None else _check_bounds(bounds),
    )


def grow(volume: TSDFVolume, capacity: int) -> TSDFVolume:
    """The same volume with a pool of `capacity` >= current slots (new slots empty)."""
    extra = capacity - volume.capacity
    if extra < 0:
        raise ValueError(f"capacity: {capacity} is below the current {volume.capacity}")
    pad = lambda a, fill: jnp.concatenate([a, jnp.full((extra,) + a.shape[1:], fill, a.dtype)])
    return dataclasses.replace(
        volume, tsdf=pad(volume.tsdf, 1.0), weight=pad(volume.weight, 0.0),
        colour=pad(volume.colour, 0.0), block_coords=pad(volume.block_coords, 0))


def create_dense(bounds, voxel_size: float = 0.02, truncation: float | None = None, *,
                 max_weight: float = 64.0, depth_min: float = 0.1,
                 depth_max: float = 10.0) -> DenseTSDF:
    """Empty dense grid covering bounds = (min [3], max [3]); origin = min (a voxel centre)."""
    trunc = _check_params(voxel_size, truncation, max_weight, depth_min, depth_max)
    lo, hi = _check_bounds(bounds)
    dims = tuple(int(np.floor((h - l) / voxel_size)) + 1 for l, h in zip(lo, hi, strict=True))
    return DenseTSDF(
        tsdf=jnp.ones(dims, jnp.float32), weight=jnp.zeros(dims, jnp.float32),
        colour=jnp.zeros(dims + (3,), jnp.float32), origin=_as_origin(lo),
        voxel_size=float(voxel_size), truncation=trunc, max_weight=float(max_weight),
        depth_min=float(depth_min), depth_max=float(depth_max))


def bounds_from_frames(depths, T_wcs, K, *, depth_max: float = 10.0, margin: float = 0.1,
                       stride: int = 4) -> Bounds:
    """World AABB of camera centres and valid depth points: depths [N, H, W], T_wcs [N, 4, 4]."""
    depths = np.asarray(depths, np.float64)
    T_wcs = np.asarray(T_wcs, np.float64)
    if depths.ndim != 3 or T_wcs.shape != (depths.shape[0], 4, 4):
        raise ValueError(f"depths/T_wcs: need [N, H, W] and [N, 4, 4], got {depths.shape}, "
                         f"{T_wcs.shape}")
    K = np.asarray(K, np.float64)
    H, W = depths.shape[1:]
    v, u = np.mgrid[0:H:stride, 0:W:stride]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], -1)
    pts = [T_wcs[:, :3, 3]]
    for d, T in zip(depths[:, ::stride, ::stride], T_wcs, strict=True):
        ok = np.isfinite(d) & (d > 0) & (d <= depth_max)
        pc = rays[ok] * d[ok][:, None]
        pts.append(pc @ T[:3, :3].T + T[:3, 3])
    pts = np.concatenate(pts)
    return tuple(pts.min(0) - margin), tuple(pts.max(0) + margin)
