"""Per-tile culling for the ray caster: which primitives can a tile of pixels see?

Tiles are TILE pixels. Each primitive's local bounding box is clipped against the plane
z = NEAR in front of the camera and projected; the bounding rectangle of the projected
vertices contains the primitive's image (perspective maps the clipped convex box to a convex
polygon). A tile keeps up to SLOTS[kind] primitives whose rectangle overlaps it per round;
their intersection constants are gathered into dense arrays [T, K, C], so the tracer reads
them as plain loop inputs. Tiles with more candidates take further rounds (rarely > 1).
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.data.synthetic.primitives import (
    BOX,
    CYLINDER,
    KIND_COUNT,
    KIND_START,
    PLANE,
    SPHERE,
    Scene,
)
from gr_jax.geometry.camera import Intrinsics

TILE = (16, 32)  # tile height, width in pixels
SLOTS = {PLANE: 3, BOX: 4, CYLINDER: 2, SPHERE: 2}  # candidate primitives per tile and kind
NEAR = 1e-2  # metres; surfaces closer to the camera centre than this are not culled exactly
MARGIN = 1.0  # pixels of slack around each projected rectangle
KINDS = (PLANE, BOX, CYLINDER, SPHERE)

_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8)
                   if np.sum(_SIGNS[i] != _SIGNS[j]) == 1])


def kind_slice(kind: int) -> slice:
    return slice(KIND_START[kind], KIND_START[kind] + KIND_COUNT[kind])


def tile_grid(intr: Intrinsics) -> tuple[int, int]:
    """(rows, columns) of tiles covering the image."""
    return -(-intr.height // TILE[0]), -(-intr.width // TILE[1])


def tile_directions(intr: Intrinsics) -> jax.Array:
    """[T, 3, h * w] camera rays (z = 1) through the pixel centres of each tile."""
    th, tw = TILE
    ny, nx = tile_grid(intr)
    v = (jnp.arange(ny) * th)[:, None] + jnp.arange(th)
    u = (jnp.arange(nx) * tw)[:, None] + jnp.arange(tw)
    y = (v.astype(jnp.float32) - intr.cy) / intr.fy
    x = (u.astype(jnp.float32) - intr.cx) / intr.fx
    shape = (ny, nx, th, tw)
    xx = jnp.broadcast_to(x[None, :, None, :], shape)
    yy = jnp.broadcast_to(y[:, None, :, None], shape)
    d = jnp.stack([xx, yy, jnp.ones(shape, jnp.float32)], axis=2)
    return d.reshape(ny * nx, 3, -1)


def tiles_to_image(a: jax.Array, intr: Intrinsics) -> jax.Array:
    """Per-tile pixel values [T, h * w, ...] -> image [H, W, ...]."""
    th, tw = TILE
    ny, nx = tile_grid(intr)
    a = a.reshape(ny, nx, th, tw, *a.shape[2:])
    a = jnp.swapaxes(a, 1, 2).reshape(ny * th, nx * tw, *a.shape[4:])
    return a[: intr.height, : intr.width]


def image_to_tiles(a: jax.Array, intr: Intrinsics, fill=0) -> jax.Array:
    """Image [H, W, ...] -> per-tile pixel values [T, h * w, ...] (padding filled with fill)."""
    th, tw = TILE
    ny, nx = tile_grid(intr)
    rest = a.shape[2:]
    pad = [(0, ny * th - intr.height), (0, nx * tw - intr.width)] + [(0, 0)] * len(rest)
    a = jnp.pad(a, pad, constant_values=fill).reshape(ny, th, nx, tw, *rest)
    return jnp.swapaxes(a, 1, 2).reshape(ny * nx, th * tw, *rest)


def primitive_constants(scene: Scene, R_wc: jax.Array, origin: jax.Array) -> dict:
    """Per kind [N_kind, C] intersection constants of this view (see trace.py for their use)."""
    n = scene.rot[kind_slice(PLANE), :, 2]
    plane = jnp.concatenate([n @ R_wc, jnp.sum(n * (scene.center[kind_slice(PLANE)] - origin),
                                               -1, keepdims=True)], 1)
    rb = scene.rot[kind_slice(BOX)]
    G = jnp.einsum("bji,jk->bik", rb, R_wc)  # camera direction -> box-local direction
    o_l = jnp.einsum("bji,bj->bi", rb, origin - scene.center[kind_slice(BOX)])
    half = scene.size[kind_slice(BOX)]
    box = jnp.concatenate([G.reshape(-1, 9), -half - o_l, half - o_l], 1)
    cyl = jnp.concatenate([origin - scene.center[kind_slice(CYLINDER)],
                           scene.size[kind_slice(CYLINDER)][:, ::2]], 1)
    oc = origin - scene.center[kind_slice(SPHERE)]
    sph = jnp.concatenate([oc @ R_wc, (jnp.sum(oc * oc, -1)
                                       - scene.size[kind_slice(SPHERE), 0] ** 2)[:, None]], 1)
    return {PLANE: plane, BOX: box, CYLINDER: cyl, SPHERE: sph}


def screen_rects(scene: Scene, intr: Intrinsics, R_wc, origin) -> tuple[jax.Array, jax.Array]:
    """Pixel rectangles [P, 4] (u_min, u_max, v_min, v_max) and visibility [P] of primitives."""
    local = jnp.asarray(_SIGNS, jnp.float32)[None] * scene.size[:, None]
    world = scene.center[:, None] + jnp.einsum("pij,pkj->pki", scene.rot, local)
    cam = (world - origin) @ R_wc
    a, b = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]
    za, zb = a[..., 2], b[..., 2]
    cross = (za - NEAR) * (zb - NEAR) < 0
    lam = (NEAR - za) / jnp.where(cross, zb - za, 1.0)
    pts = jnp.concatenate([cam, a + lam[..., None] * (b - a)], axis=1)
    ok = jnp.concatenate([cam[..., 2] >= NEAR, cross], axis=1)
    z = jnp.maximum(pts[..., 2], NEAR)
    u = intr.fx * pts[..., 0] / z + intr.cx
    v = intr.fy * pts[..., 1] / z + intr.cy
    lo = lambda x: jnp.min(jnp.where(ok, x, jnp.inf), axis=1)
    hi = lambda x: jnp.max(jnp.where(ok, x, -jnp.inf), axis=1)
    rect = jnp.stack([lo(u), hi(u), lo(v), hi(v)], axis=1)
    return rect, jnp.any(ok, axis=1) & scene.active


def tile_candidates(scene: Scene, intr: Intrinsics, R_wc, origin) -> jax.Array:
    """[T, P] whether primitive p may be visible in tile t."""
    th, tw = TILE
    ny, nx = tile_grid(intr)
    rect, visible = screen_rects(scene, intr, R_wc, origin)
    u0 = jnp.tile(jnp.arange(nx) * tw - 0.5 - MARGIN, ny)[:, None]
    v0 = jnp.repeat(jnp.arange(ny) * th - 0.5 - MARGIN, nx)[:, None]
    return (visible[None] & (rect[None, :, 1] >= u0) & (rect[None, :, 0] <= u0 + tw + 2 * MARGIN)
            & (rect[None, :, 3] >= v0) & (rect[None, :, 2] <= v0 + th + 2 * MARGIN))


MAX_ROUNDS = max(-(-KIND_COUNT[k] // SLOTS[k]) for k in KINDS)


def rank_candidates(cand: jax.Array) -> tuple[dict, jax.Array]:
    """Per kind, each tile's candidates first: (index within kind [T, MAX_ROUNDS * K], valid),
    and the number of slot rounds [] the most crowded tile needs."""
    ranked, rounds = {}, jnp.asarray(1, jnp.int32)
    for kind in KINDS:
        c = cand[:, kind_slice(kind)]
        n, k = c.shape[1], SLOTS[kind]
        _, idx = jax.lax.top_k(c.astype(jnp.float32) - 1e-3 * jnp.arange(n), n)
        valid = jnp.take_along_axis(c, idx, axis=1)
        pad = MAX_ROUNDS * k - n
        ranked[kind] = (jnp.pad(idx, ((0, 0), (0, pad))), jnp.pad(valid, ((0, 0), (0, pad))))
        rounds = jnp.maximum(rounds, (jnp.max(jnp.sum(c, axis=1)) + k - 1) // k)
    return ranked, rounds


def round_slots(const: dict, ranked: dict, r: jax.Array) -> dict:
    """Slot round r: per kind (constants [T, K, C], valid [T, K], global ids [T, K])."""
    out = {}
    for kind in KINDS:
        idx, valid = (jax.lax.dynamic_slice_in_dim(a, r * SLOTS[kind], SLOTS[kind], axis=1)
                      for a in ranked[kind])
        out[kind] = (const[kind][idx], valid, (idx + KIND_START[kind]).astype(jnp.int32))
    return out
