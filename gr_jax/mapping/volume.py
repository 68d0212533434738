"""TSDF volume pytrees: the block-sparse `TSDFVolume` and the dense reference `DenseTSDF`.

Voxel (i, j, k) (integer, global) has its centre at `origin + (i, j, k) * voxel_size`. The
block-sparse volume stores fixed-size blocks of `block_size^3` voxels in a pool of `capacity`
slots on device; block b covers global voxels `b * block_size + [0, block_size)`. Everything
that says which slot holds which block lives on device too (a hash table from block coordinate
to slot, a stack of free slots), so a frame is fused by one jitted step without a host round
trip. TSDF values are truncated signed distances divided by `truncation`, in [-1, 1], positive
in front of the surface; weight 0 marks a voxel never observed.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

Bounds = tuple[tuple[float, float, float], tuple[float, float, float]]

_static = dict(static=True)

# Counters in TSDFVolume.stats: what a frame could not do, so that it is reported, never silent.
STATS = ("overflow_blocks", "frame_overflow_blocks", "lost_touches", "hash_failures")
CHANNELS = 5  # tsdf, weight, r, g, b


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TSDFVolume:
    """Block-sparse TSDF: a fixed pool of blocks, each `block_size^3` voxels flattened x-major.

    voxels: [C + 1, 5, B^3] float32 channels (tsdf, weight, r, g, b) per slot; row C is scratch
    that padded work writes to. block_coords: [C, 3] int32; used, dirty: [C] bool (dirty =
    changed since the last extraction); table: [T] int32 hash table (hashing.py); free: [C]
    int32 stack of free slots, its top at n_free - 1; stats: [len(STATS)] int32 counters.
    Static: origin (x, y, z), voxel_size, truncation (metres), max_weight, depth_min/depth_max
    (metres), block_size, frame_blocks (most blocks one frame may touch), bounds (None =
    unbounded, else world (min, max)).
    """

    voxels: jax.Array
    block_coords: jax.Array
    used: jax.Array
    dirty: jax.Array
    table: jax.Array
    free: jax.Array
    n_free: jax.Array
    stats: jax.Array
    origin: tuple[float, float, float] = dataclasses.field(metadata=_static)
    voxel_size: float = dataclasses.field(metadata=_static)
    truncation: float = dataclasses.field(metadata=_static)
    max_weight: float = dataclasses.field(metadata=_static)
    depth_min: float = dataclasses.field(metadata=_static)
    depth_max: float = dataclasses.field(metadata=_static)
    block_size: int = dataclasses.field(metadata=_static)
    frame_blocks: int = dataclasses.field(metadata=_static)
    bounds: Bounds | None = dataclasses.field(default=None, metadata=_static)

    @property
    def capacity(self) -> int:
        """Number of block slots in the pool."""
        return int(self.block_coords.shape[0])

    @property
    def num_blocks(self) -> jax.Array:
        """[] int32 slots in use."""
        return self.capacity - self.n_free

    @property
    def tsdf(self) -> jax.Array:
        """[C, B^3] truncated SDF / truncation."""
        return self.voxels[:-1, 0]

    @property
    def weight(self) -> jax.Array:
        """[C, B^3] fusion weight (0 = never observed)."""
        return self.voxels[:-1, 1]

    @property
    def colour(self) -> jax.Array:
        """[C, B^3, 3] mean colour."""
        return jnp.moveaxis(self.voxels[:-1, 2:], 1, 2)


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


def table_size(capacity: int) -> int:
    """Hash table positions for a pool of `capacity` slots: a power of two >= 4 * capacity.

    At a load of 1/4 a key is almost never more than a few probes from its hash.
    """
    return 1 << max(4, int(np.ceil(np.log2(4 * capacity))))


def create_volume(voxel_size: float = 0.02, truncation: float | None = None, *,
                  capacity: int = 8192, block_size: int = 8, max_weight: float = 64.0,
                  depth_min: float = 0.1, depth_max: float = 10.0, origin=(0.0, 0.0, 0.0),
                  bounds=None, frame_blocks: int = 4096) -> TSDFVolume:
    """Empty block-sparse volume; truncation defaults to 3 voxels; bounds optional (min, max).

    capacity: block slots on device (fixed: memory is capacity * block_size^3 * 20 bytes);
    frame_blocks: the most blocks one frame may touch (more are counted, not fused).
    """
    trunc = _check_params(voxel_size, truncation, max_weight, depth_min, depth_max)
    if capacity < 1 or block_size < 2 or frame_blocks < 1:
        raise ValueError("capacity/block_size/frame_blocks: need >= 1 / >= 2 / >= 1, got "
                         f"{capacity}, {block_size}, {frame_blocks}")
    nv = block_size**3
    voxels = jnp.zeros((capacity + 1, CHANNELS, nv), jnp.float32).at[:, 0].set(1.0)
    return TSDFVolume(
        voxels=voxels,
        block_coords=jnp.zeros((capacity, 3), jnp.int32),
        used=jnp.zeros(capacity, bool),
        dirty=jnp.zeros(capacity, bool),
        table=jnp.full(table_size(capacity), -1, jnp.int32),
        free=jnp.arange(capacity - 1, -1, -1, dtype=jnp.int32),
        n_free=jnp.asarray(capacity, jnp.int32),
        stats=jnp.zeros(len(STATS), jnp.int32),
        origin=_as_origin(origin),
        voxel_size=float(voxel_size), truncation=trunc, max_weight=float(max_weight),
        depth_min=float(depth_min), depth_max=float(depth_max), block_size=int(block_size),
        frame_blocks=int(frame_blocks),
        bounds=None if bounds is None else _check_bounds(bounds),
    )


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


def from_blocks(like: TSDFVolume, coords, voxels, capacity: int | None = None) -> TSDFVolume:
    """A volume with `like`'s settings holding blocks coords [M, 3] with voxels [M, 5, B^3]."""
    from gr_jax.mapping import hashing

    coords = np.asarray(coords, np.int32).reshape(-1, 3)
    M = len(coords)
    C = max(M, 1) if capacity is None else int(capacity)
    if M > C:
        raise ValueError(f"capacity: {C} slots cannot hold {M} blocks")
    empty = create_volume(like.voxel_size, like.truncation, capacity=C,
                          block_size=like.block_size, max_weight=like.max_weight,
                          depth_min=like.depth_min, depth_max=like.depth_max, origin=like.origin,
                          bounds=like.bounds, frame_blocks=like.frame_blocks)
    block_coords = empty.block_coords.at[:M].set(jnp.asarray(coords))
    used = jnp.arange(C) < M
    table, _ = hashing.build(block_coords, used, empty.table.shape[0])
    return dataclasses.replace(
        empty, voxels=empty.voxels.at[:M].set(jnp.asarray(voxels, jnp.float32)),
        block_coords=block_coords, used=used, dirty=used, table=table,
        free=jnp.concatenate([jnp.arange(C - 1, M - 1, -1, dtype=jnp.int32),
                              jnp.zeros(M, jnp.int32)]),
        n_free=jnp.asarray(C - M, jnp.int32))
