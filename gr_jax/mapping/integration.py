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
from jax import lax

from gr_jax._checks import check_same, check_trailing
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.poses import invert
from gr_jax.mapping.blocks import allocate, check_reach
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


def _camera_xyz(g, origin, voxel_size: float, T_wc, rows=(0, 1, 2)):
    """Camera coordinates (one [...] array per row) of voxel indices g = (gx, gy, gz) [...]."""
    T_cw = invert(T_wc)
    R, t = T_cw[:3, :3], T_cw[:3, 3]
    A = R * voxel_size
    c = R @ jnp.asarray(origin, jnp.float32) + t
    return [A[r, 0] * g[0] + A[r, 1] * g[1] + A[r, 2] * g[2] + c[r] for r in rows]


def _project(g, origin, voxel_size: float, T_wc, K, shape):
    """(pix [...] int32 nearest pixel or H*W when unseen, z [...]) of voxel indices g.

    g = (gx, gy, gz), each [...] float32: one array per axis keeps the arithmetic vectorised.
    """
    H, W = shape
    x, y, z = _camera_xyz(g, origin, voxel_size, T_wc)
    in_front = z > EPS_Z
    inv_z = 1.0 / jnp.where(in_front, z, 1.0)  # one division per voxel, not two
    u = jnp.floor(K[0, 0] * x * inv_z + K[0, 2] + 0.5)
    v = jnp.floor(K[1, 1] * y * inv_z + K[1, 2] + 0.5)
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
    g = jnp.meshgrid(*axes, indexing="ij")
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


_CHUNK = 64  # blocks per update iteration (32k voxels)


def materialise(pred, f, *args):
    """f(*args) computed once into buffers: XLA does not fuse across a conditional.

    Fused into their consumers, the projection and the frame gathers were recomputed for each
    of the five channels (and once per consumer), ~4x the work. pred must be true at run time;
    it is a traced value so that XLA cannot fold the conditional away.
    """
    out = jax.eval_shape(f, *args)
    zeros = lambda *_: jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), out)
    return lax.cond(pred, f, zeros, *args)


def update_blocks(volume: TSDFVolume, depth, rgb, T_wc, K, slots, coords, count) -> jax.Array:
    """voxels after fusing the frame into blocks slots [P] at coords [P, 3] (first count).

    A loop over chunks of the touched blocks, each gathered, updated and written back in place,
    so the work follows the blocks touched, not the padded P.
    """
    table = _frame_table(depth, rgb, volume.depth_min, volume.depth_max)
    channels = [table[:, k] for k in range(4)]
    C, P = volume.capacity, slots.shape[0]
    pad = -P % _CHUNK
    slots = jnp.concatenate([slots, jnp.full(pad, C, jnp.int32)])
    coords = jnp.concatenate([coords, jnp.zeros((pad, 3), jnp.int32)])
    offsets = _local_offsets(volume.block_size)

    def body(i, voxels):
        s = lax.dynamic_slice_in_dim(slots, i * _CHUNK, _CHUNK)
        c = lax.dynamic_slice_in_dim(coords, i * _CHUNK, _CHUNK) * volume.block_size
        g = [c[:, k:k + 1].astype(jnp.float32) + offsets[:, k] for k in range(3)]
        live = s[0] >= 0  # always true; opaque to XLA
        pix = materialise(live, lambda g: _project(g, volume.origin, volume.voxel_size, T_wc,
                                                    K, depth.shape)[0], g)
        obs = materialise(live, lambda p: [ch.at[p].get(mode="promise_in_bounds")
                                            for ch in channels], pix)
        z = _camera_xyz(g, volume.origin, volume.voxel_size, T_wc, rows=(2,))[0]
        obs = materialise(live, lambda o, z: _observations(o, z, volume.truncation), obs, z)
        return voxels.at[s].set(_running_average(voxels[s], obs, volume.max_weight))

    n = (count + _CHUNK - 1) // _CHUNK
    return lax.fori_loop(0, n, body, volume.voxels)


def _observations(obs, z, truncation: float) -> jax.Array:
    """[Q, 5, V] per-voxel observation (tsdf, 1 if it updates else 0, r, g, b).

    obs: (depth, r, g, b) [Q, V] each at the voxels' pixels; z [Q, V] voxel camera depth.
    """
    sdf = obs[0] - z
    upd = (obs[0] > 0) & (sdf >= -truncation)
    return jnp.stack([jnp.minimum(sdf / truncation, 1.0), upd.astype(jnp.float32), *obs[1:]], 1)


def _running_average(old, obs, max_weight: float) -> jax.Array:
    """Blocks old [Q, 5, V] updated by observations obs [Q, 5, V] (see _observations).

    The same arithmetic as `_update`: (value * w + obs) / (w + 1) and min(w + 1, max_weight)
    where the voxel updates, unchanged elsewhere; as one expression over the five channels so
    XLA emits one vectorised loop (per-channel expressions stacked were ~4x slower).
    """
    w = old[:, 1:2]
    hit = obs[:, 1:2]
    w1 = w + hit
    weight = (jnp.arange(old.shape[1]) == 1)[None, :, None]
    return jnp.where(weight, jnp.minimum(w1, max_weight),
                     jnp.where(hit > 0, (old * w + obs) / w1, old))


def integrate_step(volume: TSDFVolume, depth, rgb, T_wc, K, stride: int = 1) -> TSDFVolume:
    """One frame into a block-sparse volume: allocation, lookup and voxel update (jittable)."""
    volume, slots, coords, count = allocate(volume, depth, T_wc, K, stride)
    voxels = update_blocks(volume, depth, rgb, T_wc, K, slots, coords, count)
    return dataclasses.replace(volume, voxels=voxels)


def _step_counted(volume: TSDFVolume, depth, rgb, T_wc, K, stride: int = 1):
    """(volume after the frame, its n_free, its stats): the counters as outputs of their own,
    which outlive the volume's buffers when the next step takes them (donation)."""
    volume = integrate_step(volume, depth, rgb, T_wc, K, stride)
    return volume, volume.n_free, volume.stats


step = jax.jit(integrate_step, static_argnames=("stride",))
step_donated = jax.jit(_step_counted, static_argnames=("stride",), donate_argnums=0)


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
    """Validated float32 arrays (depth, rgb in [0, 1], T_wc, K); uint8 rgb is scaled.

    Host (numpy) input stays numpy, converted on the host: a jitted call moves it to the
    device in its own fast path, where `jnp.asarray` per array cost ~0.5 ms of Python dispatch
    each (a fifth of a frame's integration at 320x240). Device arrays stay on the device.
    """
    K = as_K(K)
    check_frame(depth, rgb, T_wc, K)

    def f32(a):
        return a.astype(jnp.float32) if isinstance(a, jax.Array) else np.asarray(a, np.float32)

    try:
        integer = np.issubdtype(rgb.dtype, np.integer)
    except (AttributeError, TypeError):  # no dtype, or one NumPy does not know (torch's)
        rgb = np.asarray(rgb)
        integer = np.issubdtype(rgb.dtype, np.integer)
    if integer:
        rgb = f32(rgb) / 255.0
    return f32(depth), f32(rgb), f32(T_wc), f32(K)


def integrate(volume: TSDFVolume | DenseTSDF, depth, rgb, T_wc, K) -> TSDFVolume | DenseTSDF:
    """Fuse depth [H, W] + rgb [H, W, 3] seen from T_wc [4, 4] with K [3, 3] -> new volume.

    K may be an Intrinsics. Pure: the input volume is left intact. Dense volumes take the
    jitted projection and update of every voxel; block-sparse volumes one jitted step that
    allocates the touched blocks on device and updates them. `TSDFFusion` updates the pool in
    place and handles a full pool.
    """
    depth, rgb, T_wc, K = as_frame(depth, rgb, T_wc, K)
    if isinstance(volume, DenseTSDF):
        table, pix, z = _project_dense(depth, rgb, T_wc, K, volume.weight, origin=volume.origin,
                                       voxel_size=volume.voxel_size, depth_min=volume.depth_min,
                                       depth_max=volume.depth_max)
        return _fuse_dense(volume, table, pix, z)
    if not isinstance(volume, TSDFVolume):
        raise ValueError(f"volume: expected TSDFVolume or DenseTSDF, got {type(volume).__name__}")
    check_reach(volume)
    return step(volume, depth, rgb, T_wc, K, stride=1)
