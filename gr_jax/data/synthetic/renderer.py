"""Pure jitted ray caster: scene + intrinsics + T_wc -> RGB, metric z-depth, normals, primitive id.

Rays are cast on a half-pixel grid: per pixel the samples at offsets {-1/2, 0, 1/2}^2. The
centre sample gives depth, normal and primitive id exactly at the pixel centre; colour is the
trapezoid-rule integral over the pixel footprint (weights 1/4, 1/2, 1/4 per axis), so edges and
textures are area-sampled as a sensor does, and textures are trilinearly filtered from mip
chains at the sample spacing. Ray directions have camera z = 1, so the ray parameter is z-depth.

Speed (CPU): the image is cut into tiles (`cull.TILE`; samples on tile borders are cast by both
neighbours) and each tile is traced against the few primitives whose projected bounds overlap
it. A frame in which some tile has more candidates than slots is traced against every
primitive instead (same result, slower). Work runs in stages (trace, surface, colour), each a
loop over groups of tiles: a loop boundary is the one thing CPU XLA will not fuse across, and
fusing a stage into its consumers would recompute it once per consumer.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax._checks import check_trailing
from gr_jax.data.synthetic import shading
from gr_jax.data.synthetic.cull import (
    KINDS,
    SLOTS,
    TILE,
    gather_slots,
    primitive_constants,
    tile_candidates,
    tile_directions,
    tile_grid,
)
from gr_jax.data.synthetic.primitives import KIND_COUNT, Scene
from gr_jax.data.synthetic.trace import trace, unpack_key
from gr_jax.geometry.camera import Intrinsics

TILES_PER_STEP = 32  # tiles per loop step: cache-sized work


def _trapezoid(x: jax.Array, axis: int) -> jax.Array:
    n = (x.shape[axis] - 1) // 2
    take = lambda start: jax.lax.slice_in_dim(x, start, start + 2 * n - 1, stride=2, axis=axis)
    return 0.25 * take(0) + 0.5 * take(1) + 0.25 * take(2)


def _stage(fn, *xs):
    """lax.map over tile groups (see the module docstring for why stages are loops)."""
    return jax.lax.map(lambda a: fn(*a), xs)


def _geometry(scene: Scene, R_wc, origin, fx, d, t, idx):
    """Stage 2 on tiles [G, S]: hit points, normals, uv, tile scale, texture footprint."""
    d_w = [R_wc[i, 0] * d[0] + R_wc[i, 1] * d[1] + R_wc[i, 2] * d[2] for i in range(3)]
    p_w = [origin[i] + t * d_w[i] for i in range(3)]
    n_w, uv, scale = shading.surface(scene, jnp.maximum(idx, 0), p_w)
    ray2 = d_w[0] * d_w[0] + d_w[1] * d_w[1] + d_w[2] * d_w[2]
    cos = jnp.abs(n_w[0] * d_w[0] + n_w[1] * d_w[1] + n_w[2] * d_w[2]) * jax.lax.rsqrt(ray2)
    footprint = 0.5 * t / fx * jax.lax.rsqrt(jnp.maximum(cos, 0.05))
    return jnp.stack(p_w), jnp.stack(n_w), jnp.stack(uv), scale, footprint


def _colour(scene: Scene, idx, p_w, n_w, uv, scale, footprint):
    """Stage 3 on tiles [G, S]: shaded colour [G, S, 3] of every sample (0 where nothing is hit)."""
    irr = shading.irradiance(scene, list(p_w), list(n_w))
    colour = shading.albedo(scene, jnp.maximum(idx, 0), list(uv), scale, footprint)
    colour = colour * irr[..., None]
    return jnp.where((idx >= 0)[..., None], jnp.clip(colour, 0.0, 1.0), 0.0)


def _render_one(scene: Scene, intr: Intrinsics, T_wc: jax.Array) -> dict[str, jax.Array]:
    th, tw = TILE
    ny, nx = tile_grid(intr)
    n_tiles = ny * nx
    steps = -(-n_tiles // TILES_PER_STEP)
    pad = steps * TILES_PER_STEP - n_tiles
    R_wc, origin = T_wc[:3, :3], T_wc[:3, 3]
    dirs = tile_directions(intr)
    dirs = jnp.concatenate([dirs, jnp.ones((pad,) + dirs.shape[1:], dirs.dtype)])
    d = jnp.moveaxis(dirs.reshape(steps, TILES_PER_STEP, *dirs.shape[1:]), 2, 1)
    const = primitive_constants(scene, R_wc, origin)
    cand = tile_candidates(scene, intr, R_wc, origin)
    cand = jnp.concatenate([cand, jnp.zeros((pad, cand.shape[1]), bool)])

    def group(a):  # [T, K, ...] -> [steps, K, ..., G, 1]
        a = a.reshape(steps, TILES_PER_STEP, *a.shape[1:])
        return jnp.moveaxis(a, 1, -1)[..., None]

    def traced(slots: dict[int, int]):
        def go(_):
            sl, _ = gather_slots(const, cand, slots)
            sl = {k: tuple(group(a) for a in v) for k, v in sl.items()}
            return _stage(lambda dd, s: trace(dd, s, R_wc), d, sl)
        return go

    _, overflow = gather_slots(const, cand, SLOTS)
    key = jax.lax.cond(overflow, traced({k: KIND_COUNT[k] for k in KINDS}), traced(SLOTS), None)
    t, idx = unpack_key(key)
    t = jnp.where(idx >= 0, t, 0.0)
    geo = _stage(lambda dd, tt, ii: _geometry(scene, R_wc, origin, intr.fx, dd, tt, ii),
                 d, t, idx)
    colour = _stage(lambda ii, *g: _colour(scene, ii, *g), idx, *geo)
    grid = lambda a: a.reshape(-1, 2 * th + 1, 2 * tw + 1, *a.shape[3:])
    centre = lambda a: grid(a)[:, 1::2, 1::2]
    tiles = dict(rgb=_trapezoid(_trapezoid(grid(colour), 1), 2), depth=centre(t),
                 normal=centre(jnp.moveaxis(geo[1], 1, -1)) @ R_wc,
                 prim_id=centre(idx).astype(jnp.int32))

    def image(a):
        a = a[:n_tiles].reshape(ny, nx, th, tw, *a.shape[3:])
        a = jnp.swapaxes(a, 1, 2).reshape(ny * th, nx * tw, *a.shape[4:])
        return a[: intr.height, : intr.width]

    return {k: image(v) for k, v in tiles.items()}


_render_jit = jax.jit(_render_one)


def render(scene: Scene, intrinsics: Intrinsics, T_wc) -> dict[str, jax.Array]:
    """Render T_wc [4, 4] or [B, 4, 4] -> dict(rgb [.., H, W, 3] in [0, 1], depth [.., H, W]
    z-metres (0 where nothing is hit), normal [.., H, W, 3] camera frame, prim_id [.., H, W]
    int32, -1 where nothing is hit). One jitted kernel per frame (compiled once per image size);
    a batch is rendered frame by frame, which on CPU is as fast as any batched kernel."""
    shape = check_trailing("T_wc", T_wc, (4, 4))
    if len(shape) not in (2, 3):
        raise ValueError(f"T_wc: expected [4, 4] or [B, 4, 4], got {shape}")
    T_wc = jnp.asarray(T_wc, jnp.float32)
    if T_wc.ndim == 2:
        return _render_jit(scene, intrinsics, T_wc)
    frames = [_render_jit(scene, intrinsics, T) for T in T_wc]
    return {k: jnp.stack([f[k] for f in frames]) for k in frames[0]}
