"""Block allocation for the block-sparse TSDF: which blocks a frame touches, and where they live.

Touched blocks are found as in voxel hashing (Niessner et al. 2013): every valid pixel's ray is
sampled inside the truncation band [d - truncation, d + truncation] (samples at most half a
block apart) and the block under each sample is touched. A jitted kernel computes the samples'
block keys (packed relative to the camera's block) and drops most repeats; the host finishes the
dedupe and assigns pool slots through `BlockMap`, a dict from block coordinate to slot.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.mapping.volume import TSDFVolume, grow

_BITS = 10
_HALF = 1 << (_BITS - 1)


def _ray_samples(truncation: float, block_extent: float) -> int:
    """Samples per ray so consecutive samples are at most half a block apart (>= 3)."""
    return max(3, math.ceil(2 * truncation / (0.5 * block_extent)) + 1)


@functools.partial(jax.jit, static_argnames=("origin", "voxel_size", "block_size",
                                             "truncation", "depth_min", "depth_max", "stride"))
def _touch_kernel(depth, T_wc, K, cam_block, *, origin, voxel_size, block_size, truncation,
                  depth_min, depth_max, stride):
    """[H', W', n] int32 block keys of the ray samples (-1 = none).

    Keys pack the block coordinate relative to cam_block in 10 bits per axis.
    """
    depth = depth[::stride, ::stride]
    H, W = depth.shape
    ok = jnp.isfinite(depth) & (depth >= depth_min) & (depth <= depth_max)
    d = jnp.where(ok, depth, 0.0)
    v = jnp.arange(H, dtype=jnp.float32)[:, None, None] * stride
    u = jnp.arange(W, dtype=jnp.float32)[None, :, None] * stride
    xr = (u - K[0, 2]) / K[0, 0]
    yr = (v - K[1, 2]) / K[1, 1]
    z = d[..., None] + jnp.linspace(-truncation, truncation,
                                    _ray_samples(truncation, voxel_size * block_size))
    # Block b holds voxel centres b*B .. b*B+B-1, i.e. world [(b*B - 0.5), (b*B + B - 0.5)) * vs.
    extent = voxel_size * block_size
    R = T_wc[:3, :3] / extent
    t = (T_wc[:3, 3] - jnp.asarray(origin, jnp.float32)) / extent + 0.5 / block_size
    valid = ok[..., None] & (z > 0)
    key = jnp.zeros(z.shape, jnp.int32)
    for i in range(3):
        b = jnp.floor((R[i, 0] * xr + R[i, 1] * yr + R[i, 2]) * z + t[i]).astype(jnp.int32)
        rel = b - cam_block[i] + _HALF
        valid &= (rel >= 0) & (rel < (1 << _BITS))
        key = key | (rel << ((2 - i) * _BITS))
    return jnp.where(valid, key, -1)


@jax.jit
def _drop_repeats(key):
    """Keys [H, W, n] with those equal to the key left, above or one sample nearer set to -1.

    A separate jit so XLA materialises the keys instead of recomputing them per neighbour.
    """
    left = jnp.pad(key, ((0, 0), (1, 0), (0, 0)), constant_values=-2)[:, :-1]
    up = jnp.pad(key, ((1, 0), (0, 0), (0, 0)), constant_values=-2)[:-1]
    near = jnp.pad(key, ((0, 0), (0, 0), (1, 0)), constant_values=-2)[..., :-1]
    return jnp.where((key != left) & (key != up) & (key != near), key, -1)


def camera_block(T_wc, origin, voxel_size: float, block_size: int) -> np.ndarray:
    """[3] int64 block coordinate holding the camera centre."""
    c = (np.asarray(T_wc, np.float64)[:3, 3] - np.asarray(origin, np.float64)) / voxel_size
    return np.floor(np.floor(c + 0.5) / block_size).astype(np.int64)


def touched_blocks(volume: TSDFVolume, depth, T_wc, K, stride: int = 1) -> np.ndarray:
    """Unique block coordinates [M, 3] int64 touched by depth [H, W] (every stride-th pixel)."""
    reach = (_HALF - 1) * volume.voxel_size * volume.block_size
    if volume.depth_max + volume.truncation > reach:
        raise ValueError(f"depth_max: {volume.depth_max} m is beyond the {reach:.1f} m that block "
                         "keys reach from the camera at this voxel and block size")
    cam = camera_block(T_wc, volume.origin, volume.voxel_size, volume.block_size)
    keys = np.asarray(_drop_repeats(_touch_kernel(
        jnp.asarray(depth, jnp.float32), jnp.asarray(T_wc, jnp.float32),
        jnp.asarray(K, jnp.float32), jnp.asarray(cam, jnp.int32), origin=volume.origin,
        voxel_size=volume.voxel_size, block_size=volume.block_size,
        truncation=volume.truncation, depth_min=volume.depth_min, depth_max=volume.depth_max,
        stride=stride)))
    keys = np.unique(keys[keys >= 0]).astype(np.int64)
    mask = (1 << _BITS) - 1
    rel = np.stack([keys >> (2 * _BITS), (keys >> _BITS) & mask, keys & mask], -1)
    coords = rel - _HALF + cam
    if volume.bounds is not None:
        coords = coords[_in_bounds(coords, volume)]
    return coords


def _in_bounds(coords: np.ndarray, volume: TSDFVolume) -> np.ndarray:
    """[M] bool: block's voxel centres overlap the volume's bounds box."""
    lo, hi = (np.asarray(b, np.float64) for b in volume.bounds)
    origin = np.asarray(volume.origin, np.float64)
    B, vs = volume.block_size, volume.voxel_size
    first = origin + coords * B * vs
    last = first + (B - 1) * vs
    return np.all((last >= lo) & (first <= hi), -1)


@dataclasses.dataclass
class BlockMap:
    """Host-side map from block coordinate (packed int64) to pool slot."""

    slots: dict[int, int] = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.slots)

    @classmethod
    def from_volume(cls, volume: TSDFVolume) -> BlockMap:
        """Rebuild the map from a volume's block_coords[:num_blocks]."""
        n = int(volume.num_blocks)
        keys = pack(np.asarray(volume.block_coords[:n], np.int64))
        return cls(dict(zip(keys.tolist(), range(n), strict=True)))

    def assign(self, coords: np.ndarray) -> np.ndarray:
        """Slots [M] int32 for block coordinates [M, 3], appending unseen blocks."""
        slots = self.slots
        out = []
        for k in pack(coords).tolist():
            s = slots.get(k)
            if s is None:
                s = slots[k] = len(slots)
            out.append(s)
        return np.asarray(out, np.int32)


def pack(coords: np.ndarray) -> np.ndarray:
    """Block coordinates [M, 3] (|c| < 2^20) -> int64 keys [M]."""
    c = np.asarray(coords, np.int64) + (1 << 20)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def bucket(n: int, minimum: int = 256) -> int:
    """Padded size >= n on a quarter-octave ladder (multiples of 16): kernels compile rarely."""
    size = minimum
    while size < n:
        size = int(math.ceil(size * 2**0.25 / 16) * 16)
    return size


def allocate(volume: TSDFVolume, block_map: BlockMap, depth, T_wc, K, stride: int = 1):
    """Blocks for one frame -> (volume (grown if needed), slots [P], coords [P, 3], count []).

    slots are padded to a bucket size with `capacity` (dropped by the kernel); coords [P, 3]
    int32; count = blocks in use after allocation.
    """
    coords = touched_blocks(volume, depth, T_wc, K, stride)
    if np.abs(coords).max(initial=0) >= (1 << 20):
        raise ValueError("T_wc/depth: block coordinates beyond the packable range (+-2^20)")
    slots = block_map.assign(coords)
    if len(block_map) > volume.capacity:
        cap = volume.capacity
        while cap < len(block_map):
            cap *= 2
        volume = grow(volume, cap)
    P = bucket(len(slots))
    pad = P - len(slots)
    slots = np.concatenate([slots, np.full(pad, volume.capacity, np.int32)])
    coords = np.concatenate([coords, np.zeros((pad, 3), np.int64)]).astype(np.int32)
    return volume, jnp.asarray(slots), jnp.asarray(coords), jnp.asarray(len(block_map), jnp.int32)
