"""Projective TSDF integration: one depth + colour frame into a volume.

Each voxel centre is projected into the frame (nearest pixel); with the pixel's depth d and the
voxel's camera z, sdf = d - z. Voxels with a valid depth (finite, within [depth_min,
depth_max]) and sdf >= -truncation take the observation min(1, sdf / truncation) with weight 1
into a running average; the weight saturates at max_weight. Everything else is left untouched.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax._checks import check_same, check_trailing
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.poses import invert
from gr_jax.mapping.blocks import BlockMap, allocate
from gr_jax.mapping.volume import DenseTSDF, TSDFVolume

EPS_Z = 1e-6


def _frame_table(depth, rgb, depth_min: float, depth_max: float) -> jax.Array:
    """[H*W + 1, 4] rows (clean depth, r, g, b) per pixel plus an all-zero row for "no pixel".

    Non-finite colour reads as 0 so it can never poison the colour averages.
    """
    ok = jnp.isfinite(depth) & (depth >= depth_min) & (depth <= depth_max)
    d = jnp.where(ok, depth, 0.0)
    rgb = jnp.where(jnp.isfinite(rgb), rgb, 0.0)
    rows = jnp.concatenate([d[..., None], rgb], -1).reshape(-1, 4)
    return jnp.concatenate([rows, jnp.zeros((1, 4), rows.dtype)])


def _project(g, origin, voxel_size: float, T_wc, K, shape):
    """(pix [...] int32 nearest pixel or H*W when unseen, z [...]) of voxel indices g [..., 3]."""
    H, W = shape
    T_cw = invert(T_wc)
    R, t = T_cw[:3, :3], T_cw[:3, 3]
    A = R * voxel_size
    c = R @ jnp.asarray(origin, jnp.float32) + t
    p = g[..., 0:1] * A[:, 0] + g[..., 1:2] * A[:, 1] + g[..., 2:3] * A[:, 2] + c
    z = p[..., 2]
    in_front = z > EPS_Z
    z_safe = jnp.where(in_front, z, 1.0)
    u = jnp.floor(K[0, 0] * p[..., 0] / z_safe + K[0, 2] + 0.5)
    v = jnp.floor(K[1, 1] * p[..., 1] / z_safe + K[1, 2] + 0.5)
    inside = in_front & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    pix = jnp.where(inside, v.astype(jnp.int32) * W + u.astype(jnp.int32), H * W)
    return pix, z


def _update(tsdf, weight, colour, table, pix, z, truncation: float, max_weight: float):
    """Running-average update of voxels (tsdf, weight [...], colour [..., 3]) from their pixels."""
    # pix is in range by construction; skipping the bounds handling makes the gather ~3x cheaper.
    obs = table.at[pix].get(mode="promise_in_bounds")
    d = obs[..., 0]
    sdf = d - z
    upd = (d > 0) & (sdf >= -truncation)
    w1 = weight + 1.0
    new_tsdf = jnp.where(upd, (tsdf * weight + jnp.minimum(sdf / truncation, 1.0)) / w1, tsdf)
    new_colour = jnp.where(upd[..., None],
                           (colour * weight[..., None] + obs[..., 1:]) / w1[..., None], colour)
    new_weight = jnp.where(upd, jnp.minimum(w1, max_weight), weight)
    return new_tsdf, new_weight, new_colour


# Projection and update are separate jits on purpose: fused, XLA re-derives the projection
# for every gathered channel and consumer, which made one frame ~4x slower on CPU.
@functools.partial(jax.jit, static_argnames=("origin", "voxel_size", "depth_min", "depth_max"))
def _project_dense(depth, rgb, T_wc, K, dims_like, *, origin, voxel_size, depth_min, depth_max):
    axes = [jnp.arange(n, dtype=jnp.float32) for n in dims_like.shape]
    g = jnp.stack(jnp.meshgrid(*axes, indexing="ij"), -1)
    pix, z = _project(g, origin, voxel_size, T_wc, K, depth.shape)
    return _frame_table(depth, rgb, depth_min, depth_max), pix, z


@jax.jit
def _fuse_dense(volume: DenseTSDF, table, pix, z) -> DenseTSDF:
    tsdf, weight, colour = _update(volume.tsdf, volume.weight, volume.colour, table, pix, z,
                                   volume.truncation, volume.max_weight)
    return dataclasses.replace(volume, tsdf=tsdf, weight=weight, colour=colour)


def _local_offsets(block_size: int) -> np.ndarray:
    """[B^3, 3] float32 voxel offsets inside a block, x-major (matches the pool layout)."""
    r = np.arange(block_size, dtype=np.float32)
    g = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1)
    return g.reshape(-1, 3)


@functools.partial(jax.jit, static_argnames=("origin", "voxel_size", "block_size", "depth_min",
                                             "depth_max"))
def _project_blocks(depth, rgb, T_wc, K, coords, *, origin, voxel_size, block_size, depth_min,
                    depth_max):
    g = coords.astype(jnp.float32)[:, None, :] * block_size + _local_offsets(block_size)
    pix, z = _project(g, origin, voxel_size, T_wc, K, depth.shape)
    return _frame_table(depth, rgb, depth_min, depth_max), pix, z


def _fuse_blocks_impl(volume: TSDFVolume, table, pix, z, slots, coords, count) -> TSDFVolume:
    take = lambda a: a.at[slots].get(mode="fill", fill_value=0)
    tsdf, weight, colour = _update(take(volume.tsdf), take(volume.weight), take(volume.colour),
                                   table, pix, z, volume.truncation, volume.max_weight)
    put = lambda a, x: a.at[slots].set(x, mode="drop")
    return dataclasses.replace(
        volume, tsdf=put(volume.tsdf, tsdf), weight=put(volume.weight, weight),
        colour=put(volume.colour, colour), block_coords=put(volume.block_coords, coords),
        num_blocks=jnp.maximum(volume.num_blocks, count))


_fuse_blocks = jax.jit(_fuse_blocks_impl)
_fuse_blocks_donated = jax.jit(_fuse_blocks_impl, donate_argnums=0)


def integrate_blocks(volume: TSDFVolume, depth, rgb, T_wc, K, slots, coords, count, *,
                     donate: bool = False) -> TSDFVolume:
    """Update the blocks slots [P] (pad = capacity, dropped) at coords [P, 3] from one frame.

    count: blocks in use after allocation. Two jitted kernels; with donate=True the pool is
    updated in place and the input volume is consumed.
    """
    table, pix, z = _project_blocks(depth, rgb, T_wc, K, coords, origin=volume.origin,
                                    voxel_size=volume.voxel_size, block_size=volume.block_size,
                                    depth_min=volume.depth_min, depth_max=volume.depth_max)
    fuse = _fuse_blocks_donated if donate else _fuse_blocks
    return fuse(volume, table, pix, z, slots, coords, count)


def check_frame(depth, rgb, T_wc, K) -> tuple[int, int]:
    """Validate one frame's shapes before jit; returns (H, W)."""
    ds = np.shape(depth)
    if len(ds) != 2:
        raise ValueError(f"depth: expected shape [H, W], got {ds}")
    check_trailing("rgb", rgb, (3,))
    check_same(("depth", "rgb"), ds, np.shape(rgb)[:-1])
    if np.shape(T_wc) != (4, 4):
        raise ValueError(f"T_wc: expected shape [4, 4], got {np.shape(T_wc)}")
    if np.shape(K) != (3, 3):
        raise ValueError(f"K: expected shape [3, 3], got {np.shape(K)}")
    if not np.all(np.isfinite(np.asarray(T_wc))):
        raise ValueError("T_wc: contains non-finite values")
    return ds


def as_K(K) -> np.ndarray:
    """Intrinsics or [3, 3] -> float32 [3, 3] numpy."""
    return np.asarray(K.K if isinstance(K, Intrinsics) else K, np.float32)


def as_frame(depth, rgb, T_wc, K):
    """Validated float32 device arrays (depth, rgb in [0, 1], T_wc, K); uint8 rgb is scaled."""
    K = as_K(K)
    check_frame(depth, rgb, T_wc, K)
    f32 = lambda a: jnp.asarray(a, jnp.float32)
    if np.issubdtype(np.asarray(rgb).dtype, np.integer):
        rgb = np.asarray(rgb, np.float32) / 255.0
    return f32(depth), f32(rgb), f32(T_wc), f32(K)


def integrate(volume: TSDFVolume | DenseTSDF, depth, rgb, T_wc, K) -> TSDFVolume | DenseTSDF:
    """Fuse depth [H, W] + rgb [H, W, 3] seen from T_wc [4, 4] with K [3, 3] -> new volume.

    K may be an Intrinsics. Pure: the input volume is left intact. Dense volumes take the
    jitted projection and update of every voxel; block-sparse volumes first allocate the touched
    blocks on the host (rebuilding the block map from the volume), then update those blocks.
    `TSDFFusion` keeps the map between frames and updates the pool in place.
    """
    depth, rgb, T_wc, K = as_frame(depth, rgb, T_wc, K)
    if isinstance(volume, DenseTSDF):
        table, pix, z = _project_dense(depth, rgb, T_wc, K, volume.weight, origin=volume.origin,
                                       voxel_size=volume.voxel_size, depth_min=volume.depth_min,
                                       depth_max=volume.depth_max)
        return _fuse_dense(volume, table, pix, z)
    if not isinstance(volume, TSDFVolume):
        raise ValueError(f"volume: expected TSDFVolume or DenseTSDF, got {type(volume).__name__}")
    block_map = BlockMap.from_volume(volume)
    volume, slots, coords, count = allocate(volume, block_map, depth, T_wc, K)
    return integrate_blocks(volume, depth, rgb, T_wc, K, slots, coords, count)
