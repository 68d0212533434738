"""Pure jitted ray caster: scene + intrinsics + T_wc -> RGB, metric z-depth, normals, primitive id.

Colour integrates over each pixel's footprint, as a sensor does:
- every pixel casts a ray through its centre; that sample gives depth, normal and primitive id
  exactly at the centre, and its texture is trilinearly prefiltered (mip chains) over the
  pixel's footprint on the surface, which integrates texture detail;
- pixels on geometric edges (primitive changes, creases where inverse depth bends) are
  supersampled 2 x 2 (offsets +-1/4, textures prefiltered at the half-pixel spacing) and
  averaged, which integrates what one sample cannot: partial coverage. At most EDGE_BUDGET
  of the pixels are supersampled (typically 2-8 % are edges at 320x240; more allowed for
  smaller images); further edge pixels, last in raster order of tiles, stay single-sampled.
Ray directions have camera z = 1, so the ray parameter is the z-depth.

Speed (CPU): the image is cut into tiles (`cull.TILE`) traced against the few primitives whose
projected bounds overlap them, a few slots per kind and round; a tile with more candidates
takes more rounds (the frame runs as many as its most crowded tile needs, usually one). Work
runs in stages (trace, shade), each a loop over chunks of rays: a loop boundary is the one
thing CPU XLA does not fuse across, and fusing a stage into its consumers recomputes it once
per consumer.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax._checks import check_trailing
from gr_jax.data.synthetic import shading
from gr_jax.data.synthetic.cull import (
    TILE,
    image_to_tiles,
    primitive_constants,
    rank_candidates,
    round_slots,
    tile_candidates,
    tile_directions,
    tile_grid,
    tiles_to_image,
)
from gr_jax.data.synthetic.primitives import Scene
from gr_jax.data.synthetic.trace import trace, unpack_key
from gr_jax.geometry.camera import Intrinsics

TILES_PER_STEP = 16  # tiles per trace loop step
SHADE_CHUNK = 8192  # rays per shading loop step
EDGE_BUDGET = 0.1  # most pixels supersampled at 320 wide, as a fraction of the image
PACKET = 16  # edge pixels traced together (one tile's slots)
CREASE = 1e-3  # relative second difference of inverse depth that marks a crease
SUBSAMPLES = ((-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25))


def _stage(fn, *xs):
    """lax.map over chunks (see the module docstring for why stages are loops)."""
    return jax.lax.map(lambda a: fn(*a), xs)


def _chunks(a: jax.Array, n: int, axis: int = -1) -> jax.Array:
    """Split `axis` (padded with edge values to a multiple of n) into a leading chunk axis."""
    a = jnp.moveaxis(a, axis, 0)
    pad = -a.shape[0] % n
    a = jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]) if pad else a
    a = a.reshape(-1, n, *a.shape[1:])
    return jnp.moveaxis(a, 1, axis + 1 if axis >= 0 else a.ndim + axis)


def _unchunk(a: jax.Array, size: int) -> jax.Array:
    """Inverse of _chunks along the last axis: [steps, ..., n] -> [..., size]."""
    a = jnp.moveaxis(a, 0, -2)
    return a.reshape(*a.shape[:-2], -1)[..., :size]


def edge_mask(depth: jax.Array, prim_id: jax.Array) -> jax.Array:
    """[H, W] pixels next to a primitive change or on a crease (inverse depth not affine)."""
    H, W = depth.shape
    inv = jnp.where(depth > 0, 1.0 / jnp.maximum(depth, 1e-6), 0.0)
    pid = jnp.pad(prim_id, 1, mode="edge")
    pinv = jnp.pad(inv, 1, mode="edge")
    at = lambda a, dy, dx: a[1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
    edge = jnp.zeros((H, W), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            edge = edge | (at(pid, dy, dx) != prim_id)
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        bend = jnp.abs(at(pinv, -dy, -dx) - 2 * inv + at(pinv, dy, dx))
        edge = edge | (bend > CREASE * inv)
    return edge


def _shade(scene: Scene, R_wc, origin, fx, d, t, idx, spacing) -> jax.Array:
    """Rays d [3, N] hitting primitives idx at z-depth t -> packed colour [N] (0 if no hit).

    spacing: sample spacing in pixels, for the texture prefilter."""
    d_w = [R_wc[i, 0] * d[0] + R_wc[i, 1] * d[1] + R_wc[i, 2] * d[2] for i in range(3)]
    p_w = [origin[i] + t * d_w[i] for i in range(3)]
    safe = jnp.maximum(idx, 0)
    n_w, uv, scale = shading.surface(scene, safe, p_w)
    ray2 = d_w[0] * d_w[0] + d_w[1] * d_w[1] + d_w[2] * d_w[2]
    cos = jnp.abs(n_w[0] * d_w[0] + n_w[1] * d_w[1] + n_w[2] * d_w[2]) * jax.lax.rsqrt(ray2)
    footprint = spacing * t / fx * jax.lax.rsqrt(jnp.maximum(cos, 0.05))
    irr = shading.irradiance(scene, p_w, n_w)
    rgb = [a * irr for a in shading.albedo(scene, safe, uv, scale, footprint)]
    return jnp.where(idx >= 0, shading.pack_rgb(rgb), 0)


def _normals(scene: Scene, R_wc, origin, d, t, idx) -> jax.Array:
    """Camera-frame unit normals [3, N] at the hits of rays d [3, N]."""
    p_w = [origin[i] + t * (R_wc[i, 0] * d[0] + R_wc[i, 1] * d[1] + R_wc[i, 2] * d[2])
           for i in range(3)]
    n_w, _, _ = shading.surface(scene, jnp.maximum(idx, 0), p_w)
    return jnp.stack([R_wc[0, i] * n_w[0] + R_wc[1, i] * n_w[1] + R_wc[2, i] * n_w[2]
                      for i in range(3)])


def _edge_packets(intr: Intrinsics, mask: jax.Array, n_packets: int):
    """Edge pixels in packets of PACKET pixels of one tile each (tiles in raster order).

    Returns (subsample rays [P, 3, 4 * PACKET], subsample-major; flat pixel index [P, PACKET],
    H * W where unused; tile of each packet [P]). Edges beyond n_packets stay single-sampled.
    """
    th, tw = TILE
    _, nx = tile_grid(intr)
    m = image_to_tiles(mask, intr, False)
    n_tiles, S = m.shape
    _, pick = jax.lax.top_k(m.astype(jnp.float32), S)  # each tile's edge pixels first
    count = jnp.sum(m, axis=1)
    per_tile = (count + PACKET - 1) // PACKET
    end = jnp.cumsum(per_tile)
    p = jnp.arange(n_packets)
    tile = jnp.minimum(jnp.searchsorted(end, p, side="right"), n_tiles - 1)
    slot = (p - (end - per_tile)[tile])[:, None] * PACKET + jnp.arange(PACKET)
    used = (slot < count[tile][:, None]) & (p < end[-1])[:, None]
    pix = jnp.take_along_axis(pick[tile], jnp.minimum(slot, S - 1), axis=1)
    v = (tile // nx)[:, None] * th + pix // tw
    u = (tile % nx)[:, None] * tw + pix % tw
    flat = jnp.where(used, v * intr.width + u, intr.width * intr.height)
    off = jnp.asarray(SUBSAMPLES, jnp.float32)
    x = (u[:, None] + off[None, :, :1] - intr.cx) / intr.fx
    y = (v[:, None] + off[None, :, 1:] - intr.cy) / intr.fy
    rays = jnp.stack([x, y, jnp.ones_like(x)], axis=1)  # [P, 3, 4, PACKET]
    return rays.reshape(n_packets, 3, -1), flat, tile


def _trace_groups(rays: jax.Array, slots: dict, R_wc) -> jax.Array:
    """Keys [G, S] of rays [G, 3, S] with per-group slot constants [K, ..., G, 1]."""
    d = _chunks(jnp.moveaxis(rays, 0, 1), TILES_PER_STEP, 1)  # [steps, 3, g, S]
    sl = {k: tuple(_chunks(a, TILES_PER_STEP, -2) for a in v) for k, v in slots.items()}
    keys = _stage(lambda dd, s: trace(dd, s, R_wc), d, sl)
    return keys.reshape(-1, rays.shape[-1])[:rays.shape[0]]


def _trace_rounds(rays, group_tile, const, ranked, rounds, R_wc) -> jax.Array:
    """Nearest-hit keys [G, S] of rays [G, 3, S] of tiles group_tile [G], over slot rounds."""

    def body(carry):
        r, keys = carry
        slots = round_slots(const, ranked, r)
        per_group = {k: tuple(jnp.moveaxis(a[group_tile], 0, -1)[..., None] for a in v)
                     for k, v in slots.items()}  # [K, ..., G, 1]
        return r + 1, jnp.minimum(keys, _trace_groups(rays, per_group, R_wc))

    keys = jnp.full((rays.shape[0], rays.shape[2]), jnp.inf)
    return jax.lax.while_loop(lambda c: c[0] < rounds, body, (jnp.asarray(0), keys))[1]


def _render_one(scene: Scene, intr: Intrinsics, T_wc: jax.Array,
                normals: bool) -> dict[str, jax.Array]:
    R_wc, origin = T_wc[:3, :3], T_wc[:3, 3]
    dirs = tile_directions(intr)  # [T, 3, h * w]
    const = primitive_constants(scene, R_wc, origin)
    ranked, rounds = rank_candidates(tile_candidates(scene, intr, R_wc, origin))
    key1 = _trace_rounds(dirs, jnp.arange(dirs.shape[0]), const, ranked, rounds, R_wc)
    t1, id1 = unpack_key(key1)
    mask = edge_mask(tiles_to_image(jnp.where(id1 >= 0, t1, 0.0), intr),
                     tiles_to_image(id1, intr))
    fraction = min(0.5, EDGE_BUDGET * max(1.0, 320 / intr.width))  # small images: more edges
    n_packets = max(4, -(-int(fraction * intr.width * intr.height) // PACKET))
    rays2, sel, tile = _edge_packets(intr, mask, n_packets)
    key2 = _trace_rounds(rays2, tile, const, ranked, rounds, R_wc)

    n1 = key1.size
    d1 = jnp.moveaxis(dirs, 1, 0).reshape(3, -1)
    d = jnp.concatenate([d1, jnp.moveaxis(rays2, 1, 0).reshape(3, -1)], 1)
    t, idx = unpack_key(jnp.concatenate([key1.ravel(), key2.ravel()]))
    t = jnp.where(idx >= 0, t, 0.0)
    spacing = jnp.concatenate([jnp.ones(n1), jnp.full(key2.size, 0.5)])
    n = d.shape[1]
    chunk = lambda a: _chunks(a, SHADE_CHUNK)
    packed = _stage(lambda *a: _shade(scene, R_wc, origin, intr.fx, *a),
                    chunk(d), chunk(t), chunk(idx), chunk(spacing))
    colour = jnp.stack(shading.unpack_rgb(packed.reshape(-1)[:n]), axis=-1)
    image = lambda a: tiles_to_image(a.reshape(dirs.shape[0], dirs.shape[2], *a.shape[1:]), intr)
    rgb = image(colour[:n1])
    edge_rgb = colour[n1:].reshape(sel.shape[0], len(SUBSAMPLES), -1, 3).mean(axis=1)
    rgb = rgb.reshape(-1, 3).at[sel.ravel()].set(edge_rgb.reshape(-1, 3), mode="drop")
    rgb = rgb.reshape(intr.height, intr.width, 3)
    out = dict(rgb=rgb, depth=image(t[:n1]), prim_id=image(idx[:n1]).astype(jnp.int32))
    if normals:
        n_c = _stage(lambda *a: _normals(scene, R_wc, origin, *a),
                     chunk(d1), chunk(t[:n1]), chunk(idx[:n1]))
        out["normal"] = image(_unchunk(n_c, n1).T)
    return out


_render_jit = jax.jit(_render_one, static_argnames="normals")


def render(scene: Scene, intrinsics: Intrinsics, T_wc, *,
           normals: bool = True) -> dict[str, jax.Array]:
    """Render T_wc [4, 4] or [B, 4, 4] -> dict(rgb [.., H, W, 3] in [0, 1], depth [.., H, W]
    z-metres (0 where nothing is hit), prim_id [.., H, W] int32 (-1 where nothing is hit) and,
    unless normals=False (~15 % faster), normal [.., H, W, 3] in the camera frame).

    One jitted kernel per frame (compiled once per image size); a batch is rendered frame by
    frame, which on CPU is as fast as any batched kernel."""
    shape = check_trailing("T_wc", T_wc, (4, 4))
    if len(shape) not in (2, 3):
        raise ValueError(f"T_wc: expected [4, 4] or [B, 4, 4], got {shape}")
    T_wc = jnp.asarray(T_wc, jnp.float32)
    if T_wc.ndim == 2:
        return _render_jit(scene, intrinsics, T_wc, normals=normals)
    frames = [_render_jit(scene, intrinsics, T, normals=normals) for T in T_wc]
    return {k: jnp.stack([f[k] for f in frames]) for k in frames[0]}
