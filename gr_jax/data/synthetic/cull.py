"""Per-tile culling for the ray caster: which primitives can a tile of pixels see?

Each primitive's local bounding box is clipped against the plane z = NEAR in front of the camera
and projected; the bounding rectangle of the projected vertices contains the primitive's image
(perspective maps the clipped convex box to a convex polygon). A tile keeps up to SLOTS[kind]
primitives whose rectangle overlaps it; their intersection constants are gathered into dense
arrays [T, K, C], so the tracer reads them as plain loop inputs.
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
    """[T, 3, S] camera rays (z = 1) of each tile's (2h+1) x (2w+1) half-pixel sample grid."""
    th, tw = TILE
    ny, nx = tile_grid(intr)
    v = (jnp.arange(ny) * th)[:, None] - 0.5 + 0.5 * jnp.arange(2 * th + 1)
    u = (jnp.arange(nx) * tw)[:, None] - 0.5 + 0.5 * jnp.arange(2 * tw + 1)
    y = (v.astype(jnp.float32) - intr.cy) / intr.fy
    x = (u.astype(jnp.float32) - intr.cx) / intr.fx
    shape = (ny, nx, 2 * th + 1, 2 * tw + 1)
    xx = jnp.broadcast_to(x[None, :, None, :], shape)
    yy = jnp.broadcast_to(y[:, None, :, None], shape)
    d = jnp.stack([xx, yy, jnp.ones(shape, jnp.float32)], axis=2)
    return d.reshape(ny * nx, 3, -1)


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


def gather_slots(const: dict, cand: jax.Array, slots: dict[int, int]):
    """Per kind (constants [T, K, C], valid [T, K], global ids [T, K]) and overflow (any tile
    with more candidates of a kind than slots)."""
    out, overflow = {}, jnp.asarray(False)
    for kind in KINDS:
        c = cand[:, kind_slice(kind)]
        k = slots[kind]
        order = c.astype(jnp.float32) - 1e-3 * jnp.arange(c.shape[1])
        _, idx = jax.lax.top_k(order, k)
        out[kind] = (const[kind][idx], jnp.take_along_axis(c, idx, axis=1),
                     (idx + KIND_START[kind]).astype(jnp.int32))
        overflow = overflow | jnp.any(jnp.sum(c, axis=1) > k)
    return out, overflow
