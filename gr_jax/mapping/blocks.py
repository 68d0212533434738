"""Block allocation inside the jitted step: which blocks a frame touches, and their pool slots.

Touched blocks are found as in voxel hashing (Niessner et al. 2013): every valid pixel's ray is
sampled inside the truncation band [d - truncation, d + truncation] (samples at most half a
block apart) and the block under each sample is touched. Sample keys pack the block coordinate
relative to the camera's block (10 bits per axis). Repeats are removed without a sort: keys
scatter-min into a hash table, a key that lost its position to a smaller key tries again in the
next, smaller table; what is left after the last round is counted (`lost_touches`). The unique
keys are compacted to `frame_blocks` entries, looked up in the volume's hash table, and unseen
blocks take slots from the free stack (none left: counted as `overflow_blocks`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from gr_jax.mapping import hashing
from gr_jax.mapping.volume import STATS, TSDFVolume

_BITS = 10
_HALF = 1 << (_BITS - 1)
_INT_MAX = np.iinfo(np.int32).max
_GOLDEN = (0x9E3779B1, 0x85EBCA77, 0xC2B2AE3D, 0x27D4EB2F)  # odd multipliers, one per round


def ray_samples(truncation: float, block_extent: float) -> int:
    """Samples per ray so consecutive samples are at most half a block apart (>= 3)."""
    return max(3, math.ceil(2 * truncation / (0.5 * block_extent)) + 1)


def camera_block(T_wc: jax.Array, origin, voxel_size: float, block_size: int) -> jax.Array:
    """[3] int32 block coordinate holding the camera centre."""
    c = (T_wc[:3, 3] - jnp.asarray(origin, jnp.float32)) / voxel_size
    return jnp.floor(jnp.floor(c + 0.5) / block_size).astype(jnp.int32)


def check_reach(volume: TSDFVolume) -> None:
    """Raise ValueError if depth_max is beyond what camera-relative keys can address."""
    reach = (_HALF - 1) * volume.voxel_size * volume.block_size
    if volume.depth_max + volume.truncation > reach:
        raise ValueError(f"depth_max: {volume.depth_max} m is beyond the {reach:.1f} m that block "
                         "keys reach from the camera at this voxel and block size")


def sample_keys(volume: TSDFVolume, depth, T_wc, K, cam, stride: int) -> jax.Array:
    """[H', W', n] int32 keys of the ray samples' blocks relative to cam [3] (-1 = none)."""
    depth = depth[::stride, ::stride]
    H, W = depth.shape
    ok = jnp.isfinite(depth) & (depth >= volume.depth_min) & (depth <= volume.depth_max)
    d = jnp.where(ok, depth, 0.0)
    v = jnp.arange(H, dtype=jnp.float32)[:, None, None] * stride
    u = jnp.arange(W, dtype=jnp.float32)[None, :, None] * stride
    xr = (u - K[0, 2]) / K[0, 0]
    yr = (v - K[1, 2]) / K[1, 1]
    extent = volume.voxel_size * volume.block_size
    z = d[..., None] + jnp.linspace(-volume.truncation, volume.truncation,
                                    ray_samples(volume.truncation, extent))
    # Block b holds voxel centres b*B .. b*B+B-1, i.e. world [(b*B - 0.5), (b*B + B - 0.5)) * vs.
    R = T_wc[:3, :3] / extent
    t = (T_wc[:3, 3] - jnp.asarray(volume.origin, jnp.float32)) / extent \
        + 0.5 / volume.block_size
    valid = ok[..., None] & (z > 0)
    key = jnp.zeros(z.shape, jnp.int32)
    for i in range(3):
        b = jnp.floor((R[i, 0] * xr + R[i, 1] * yr + R[i, 2]) * z + t[i]).astype(jnp.int32)
        rel = b - cam[i] + _HALF
        valid &= (rel >= 0) & (rel < (1 << _BITS))
        key = key | (rel << ((2 - i) * _BITS))
    return jnp.where(valid, key, -1)


def drop_repeats(key: jax.Array) -> jax.Array:
    """Keys [H, W, n] with those equal to the key left, above or one sample nearer set to -1."""
    # Slices, not pads: XLA fused the padded form into a pathologically slow loop (~50x).
    rep = jnp.zeros(key.shape, bool)
    rep = rep.at[:, 1:].set(key[:, 1:] == key[:, :-1])
    rep = rep.at[1:].set(rep[1:] | (key[1:] == key[:-1]))
    rep = rep.at[..., 1:].set(rep[..., 1:] | (key[..., 1:] == key[..., :-1]))
    return jnp.where(rep, -1, key)


def _round_sizes(frame_blocks: int) -> tuple[int, ...]:
    """Hash table sizes of the dedupe rounds: 4x the frame's blocks, then shrinking."""
    top = 1 << max(6, int(np.ceil(np.log2(4 * frame_blocks))))
    return tuple(max(64, top >> s) for s in (0, 2, 4, 6))


def unique_keys(keys: jax.Array, frame_blocks: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(unique [frame_blocks] int32 (INT_MAX = none), count [], lost []) of keys [M] (-1 = none).

    count is the number of distinct keys found (may exceed frame_blocks); lost counts samples
    whose key no round could place.
    """
    live = keys >= 0
    u32 = keys.astype(jnp.uint32)
    tables = []
    for r, (size, mult) in enumerate(zip(_round_sizes(frame_blocks), _GOLDEN, strict=True)):
        shift = 32 - int(np.log2(size))

        def round_(live, size=size, mult=mult, shift=shift):
            h = ((u32 * jnp.uint32(mult)) >> shift).astype(jnp.int32)
            t = jnp.full(size, _INT_MAX, jnp.int32).at[jnp.where(live, h, size)].min(
                keys, mode="drop")
            return t, live & (t[h] != keys)

        if r == 0:
            t, live = round_(live)
        else:  # later rounds only when keys are left: usually none after the second
            t, live = lax.cond(jnp.any(live), round_,
                               lambda live, size=size: (jnp.full(size, _INT_MAX, jnp.int32),
                                                        live), live)
        tables.append(t)
    found = jnp.concatenate(tables)
    has = found != _INT_MAX
    rank = jnp.cumsum(has) - 1
    out = jnp.full(frame_blocks, _INT_MAX, jnp.int32).at[
        jnp.where(has & (rank < frame_blocks), rank, frame_blocks)].set(found, mode="drop")
    return out, jnp.sum(has), jnp.sum(live)


def unpack(keys: jax.Array, cam: jax.Array) -> jax.Array:
    """Block coordinates [N, 3] int32 of camera-relative keys [N]."""
    mask = (1 << _BITS) - 1
    rel = jnp.stack([keys >> (2 * _BITS), (keys >> _BITS) & mask, keys & mask], -1)
    return rel - _HALF + cam


def in_bounds(coords: jax.Array, volume: TSDFVolume) -> jax.Array:
    """[N] bool: block's voxel centres overlap the volume's bounds box (all True if unbounded)."""
    if volume.bounds is None:
        return jnp.ones(coords.shape[0], bool)
    lo, hi = (np.asarray(b, np.float32) for b in volume.bounds)
    B, vs = volume.block_size, volume.voxel_size
    first = jnp.asarray(volume.origin, jnp.float32) + coords.astype(jnp.float32) * (B * vs)
    last = first + (B - 1) * vs
    return jnp.all((last >= lo) & (first <= hi), -1)


def _bump(stats: jax.Array, name: str, n: jax.Array) -> jax.Array:
    return stats.at[STATS.index(name)].add(n.astype(jnp.int32))


def allocate(volume: TSDFVolume, depth, T_wc, K, stride: int = 1):
    """(volume, slots [P], coords [P, 3], count []) for the blocks one frame touches.

    P = frame_blocks; slots of entries past count or not allocated are C (the scratch row).
    New blocks are registered in the hash table and marked used; the stats count what could
    not be done. Pure and jittable.
    """
    C, P = volume.capacity, volume.frame_blocks
    cam = camera_block(T_wc, volume.origin, volume.voxel_size, volume.block_size)
    keys = drop_repeats(lax.optimization_barrier(sample_keys(volume, depth, T_wc, K, cam,
                                                             stride)))
    uniq, count, lost = unique_keys(keys.reshape(-1), P)
    coords = unpack(uniq, cam)
    valid = (uniq != _INT_MAX) & in_bounds(coords, volume)
    slot = hashing.lookup(volume.table, volume.block_coords, coords, valid)
    new = valid & (slot < 0)
    rank = jnp.cumsum(new) - 1
    take = new & (rank < volume.n_free)
    new_slot = volume.free[jnp.clip(volume.n_free - 1 - rank, 0, C - 1)]
    table, placed = hashing.insert(volume.table, coords, new_slot, take)
    slot = jnp.where(slot >= 0, slot, jnp.where(placed, new_slot, C))
    n_take = jnp.sum(take)
    at_new = jnp.where(placed, new_slot, C)
    stats = _bump(volume.stats, "overflow_blocks", jnp.sum(new) - n_take)
    stats = _bump(stats, "frame_overflow_blocks", jnp.maximum(count - P, 0))
    stats = _bump(stats, "lost_touches", lost)
    stats = _bump(stats, "hash_failures", n_take - jnp.sum(placed))
    volume = volume.__class__(
        voxels=volume.voxels,
        block_coords=volume.block_coords.at[at_new].set(coords, mode="drop"),
        used=volume.used.at[at_new].set(True, mode="drop"),
        dirty=volume.dirty.at[slot].set(True, mode="drop"),
        table=table, free=volume.free, n_free=volume.n_free - n_take, stats=stats,
        **static_fields(volume))
    return volume, slot, coords, jnp.minimum(count, P)


def static_fields(volume: TSDFVolume) -> dict:
    """The static (non-array) fields of a volume, for rebuilding it."""
    return dict(origin=volume.origin, voxel_size=volume.voxel_size, truncation=volume.truncation,
                max_weight=volume.max_weight, depth_min=volume.depth_min,
                depth_max=volume.depth_max, block_size=volume.block_size,
                frame_blocks=volume.frame_blocks, bounds=volume.bounds)
