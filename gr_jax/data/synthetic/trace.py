"""Analytic ray-primitive intersection over a tile's candidate slots, rays on the last axis.

Rays are o + t * R_wc d with camera directions d (z = 1), so t is the z-depth. Constants per
slot come from `cull.primitive_constants`: plane (n_c, n.(p0 - o)); box (G = R_box^T R_wc rows,
slab bounds -h - o_l, h - o_l); vertical cylinder (o - c, r, half height); sphere
((o - c) in camera axes, |o - c|^2 - r^2). Written as an unrolled chain of elementwise ops so
XLA fuses it into a few loops over the rays (CPU reductions over a primitive axis are slow).

The nearest hit is a running minimum of one float key per ray: t with the primitive id + 1 in
the low ID_BITS mantissa bits (positive floats order like their bit patterns), so depth and id
come out of a single fused chain instead of two (CPU XLA would compute each output separately).
Depth keeps a relative precision of 2^-(24 - ID_BITS) ~ 4e-6 (rounded).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.data.synthetic.primitives import BOX, CYLINDER, PLANE, SPHERE

_INF = jnp.inf
ID_BITS = 6
MAX_DEPTH = 1e4  # metres; farther hits (and inf / NaN from degenerate rays) are misses
_LOW = (1 << ID_BITS) - 1


def pack_key(t: jax.Array, ids: jax.Array) -> jax.Array:
    """Float key ordered by t (> 0, finite; rounded) carrying primitive id (< 2^ID_BITS - 1)."""
    bits = jax.lax.bitcast_convert_type(t, jnp.int32) + (1 << (ID_BITS - 1))
    return jax.lax.bitcast_convert_type((bits & ~_LOW) | (ids + 1), jnp.float32)


def unpack_key(key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(t truncated to the key's precision, inf if none; id, -1 if none)."""
    bits = jax.lax.bitcast_convert_type(key, jnp.int32)
    t = jax.lax.bitcast_convert_type(bits & ~_LOW, jnp.float32)
    return t, (bits & _LOW) - 1


def trace(d: jax.Array, slots: dict, R_wc: jax.Array) -> jax.Array:
    """Nearest-hit keys [...] of rays d [3, ...] (decode with `unpack_key`).

    slots: {kind: (constants [K, C, ...], valid [K, ...], ids [K, ...])}, broadcast against
    the ray shape.
    """
    dx, dy, dz = d[0], d[1], d[2]
    best = jnp.full(dx.shape, _INF)

    def keep(best, t, ok, i):
        return jnp.minimum(best, jnp.where(ok & (t > 0) & (t < MAX_DEPTH), pack_key(t, i), _INF))

    dot = lambda c, j: c[j] * dx + c[j + 1] * dy + c[j + 2] * dz
    const, valid, ids = slots[PLANE]
    for s in range(const.shape[0]):
        den = dot(const[s], 0)
        best = keep(best, const[s][3] / den, valid[s] & (den < 0), ids[s])

    const, valid, ids = slots[BOX]
    for s in range(const.shape[0]):
        c = const[s]
        t_near, t_far = None, None
        for a in range(3):
            inv = 1.0 / dot(c, 3 * a)
            t1, t2 = c[9 + a] * inv, c[12 + a] * inv
            n1, f1 = jnp.minimum(t1, t2), jnp.maximum(t1, t2)
            t_near = n1 if t_near is None else jnp.maximum(t_near, n1)
            t_far = f1 if t_far is None else jnp.minimum(t_far, f1)
        best = keep(best, t_near, valid[s] & (t_far >= t_near), ids[s])

    const, valid, ids = slots[CYLINDER]
    if const.shape[0]:
        wx, wy, wz = (R_wc[i, 0] * dx + R_wc[i, 1] * dy + R_wc[i, 2] * dz for i in range(3))
        a = wx * wx + wy * wy
    for s in range(const.shape[0]):
        ox, oy, oz, r, hz = (const[s][j] for j in range(5))
        b = wx * ox + wy * oy
        disc = b * b - a * (ox * ox + oy * oy - r * r)
        t_side = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / a
        side_ok = (disc >= 0) & (jnp.abs(oz + t_side * wz) <= hz) & (t_side > 0)
        t_cap = (jnp.where(oz > 0, hz, -hz) - oz) / wz
        cx, cy = ox + t_cap * wx, oy + t_cap * wy
        cap_ok = (cx * cx + cy * cy <= r * r) & (jnp.abs(oz) > hz) & (t_cap > 0)
        t = jnp.minimum(jnp.where(side_ok, t_side, _INF), jnp.where(cap_ok, t_cap, _INF))
        best = keep(best, t, valid[s], ids[s])

    const, valid, ids = slots[SPHERE]
    aa = dx * dx + dy * dy + dz * dz
    for s in range(const.shape[0]):
        b = dot(const[s], 0)
        disc = b * b - aa * const[s][3]
        t = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / aa
        best = keep(best, t, valid[s] & (disc >= 0), ids[s])
    return best
