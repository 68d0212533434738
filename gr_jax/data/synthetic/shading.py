"""Surface shading for the ray caster: normals and texture coordinates per primitive kind,
mip-mapped trilinear texture lookup with mirror-repeat addressing, Lambertian point lights.

All functions take per-sample arrays of any shape (rays on the last axis) and vector
components as lists of such arrays. Texels and shaded colours travel as one int32 per pixel
(`pack_rgb`): a single gather per texel, and a single output per ray, which CPU XLA would
otherwise recompute once per channel.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.data.synthetic.primitives import BOX, CYLINDER, KIND_START, SPHERE, Scene


def _select(kind, options):
    out = options[-1]
    for k in range(len(options) - 2, -1, -1):
        out = jnp.where(kind == k, options[k], out)
    return out


def surface(scene: Scene, idx: jax.Array, p_w: list[jax.Array]):
    """World normal rows, texture coordinates in metres (u, v) and tile scale at hit points."""
    tab = jnp.concatenate([scene.center, scene.rot.reshape(-1, 9), scene.size,
                           scene.uv_scale[:, None]], axis=1)
    g = [col[idx] for col in tab.T]
    c, rot, (sx, sy, sz), scale = g[0:3], g[3:12], g[12:15], g[15]
    q = [p_w[j] - c[j] for j in range(3)]
    lx, ly, lz = (q[0] * rot[i] + q[1] * rot[3 + i] + q[2] * rot[6 + i] for i in range(3))
    kind = ((idx >= KIND_START[BOX]).astype(jnp.int32) + (idx >= KIND_START[CYLINDER])
            + (idx >= KIND_START[SPHERE]))
    zero, one = jnp.zeros_like(lx), jnp.ones_like(lx)

    ax, ay, az = jnp.abs(lx / sx), jnp.abs(ly / sy), jnp.abs(lz / sz)
    on_x = (ax >= ay) & (ax >= az)
    on_z = ~on_x & (az >= ay)
    on_y = ~on_x & ~on_z
    face = jnp.where(on_x, lx, jnp.where(on_z, lz, ly))
    sign = jnp.where(face < 0, -1.0, 1.0)
    axis = on_y.astype(jnp.float32) + 2.0 * on_z
    off = 0.5 * (2 * axis + (face >= 0)) * scale
    n_box = [jnp.where(on_x, sign, 0.0), jnp.where(on_y, sign, 0.0), jnp.where(on_z, sign, 0.0)]
    uv_box = [jnp.where(on_x, ly + sy, lx + sx) + off, jnp.where(on_z, ly + sy, lz + sz) + off]

    radial = jnp.sqrt(lx * lx + ly * ly)
    cap = jnp.abs(lz) * sx >= radial * sz
    inv_r = 1.0 / jnp.maximum(radial, 1e-9)
    n_cyl = [jnp.where(cap, 0.0, lx * inv_r), jnp.where(cap, 0.0, ly * inv_r),
             jnp.where(cap, jnp.sign(lz), 0.0)]
    angle = _atan2(ly, lx) * sx
    uv_cyl = [jnp.where(cap, lx, angle), jnp.where(cap, ly, lz)]
    inv_len = jax.lax.rsqrt(jnp.maximum(lx * lx + ly * ly + lz * lz, 1e-18))
    n_sph = [lx * inv_len, ly * inv_len, lz * inv_len]
    uv_sph = [angle, _atan2(lz, radial) * sx]

    n_plane = [zero, zero, one]
    n_l = [_select(kind, [n_plane[i], n_box[i], n_cyl[i], n_sph[i]]) for i in range(3)]
    uv = [_select(kind, [(lx, ly)[i], uv_box[i], uv_cyl[i], uv_sph[i]]) for i in range(2)]
    n_w = [rot[3 * i] * n_l[0] + rot[3 * i + 1] * n_l[1] + rot[3 * i + 2] * n_l[2]
           for i in range(3)]
    return n_w, uv, scale


def _atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """Branch-free atan2 (error < 1e-5 rad); XLA's CPU atan2 is ~30x slower than this."""
    ax, ay = jnp.abs(x), jnp.abs(y)
    a = jnp.minimum(ax, ay) / jnp.maximum(jnp.maximum(ax, ay), 1e-30)
    s = a * a
    r = ((((0.0208351 * s - 0.085133) * s + 0.180141) * s - 0.3302995) * s + 0.999866) * a
    r = jnp.where(ay > ax, 0.5 * jnp.pi - r, r)
    r = jnp.where(x < 0, jnp.pi - r, r)
    return jnp.where(y < 0, -r, r)


def _mirror(i: jax.Array, n: jax.Array) -> jax.Array:
    """Mirror-repeat texel index i into [0, n) for power-of-two n."""
    m = i & (2 * n - 1)
    return jnp.where(m >= n, 2 * n - 1 - m, m)


CHANNEL_BITS = 10
_MAX = (1 << CHANNEL_BITS) - 1


def pack_rgb(rgb) -> jax.Array:
    """[..., 3] values in [0, 1] -> one int32 per pixel, CHANNEL_BITS bits per channel."""
    q = [jnp.round(jnp.clip(rgb[i], 0.0, 1.0) * _MAX).astype(jnp.int32) for i in range(3)]
    return q[0] | (q[1] << CHANNEL_BITS) | (q[2] << (2 * CHANNEL_BITS))


def unpack_rgb(packed: jax.Array) -> list[jax.Array]:
    """int32 from `pack_rgb` -> [r, g, b] float32 in [0, 1]."""
    return [((packed >> (CHANNEL_BITS * i)) & _MAX).astype(jnp.float32) * (1.0 / _MAX)
            for i in range(3)]


def _fetch_level(scene: Scene, idx, s, t, level) -> list[jax.Array]:
    """Bilinear albedo rows [r, g, b] at tile coordinates (s, t) on mip `level`."""
    n = jnp.right_shift(scene.tex_size, level)
    nf = n.astype(jnp.float32)
    x, y = s * nf - 0.5, t * nf - 0.5
    x0, y0 = jnp.floor(x), jnp.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(jnp.int32), y0.astype(jnp.int32)
    off = scene.tex_offset[idx, level]
    rows = (off + _mirror(y0, n) * n, off + _mirror(y0 + 1, n) * n)
    cols = (_mirror(x0, n), _mirror(x0 + 1, n))
    at = lambda r, c: unpack_rgb(scene.texels[rows[r] + cols[c]])
    t00, t01, t10, t11 = at(0, 0), at(0, 1), at(1, 0), at(1, 1)
    return [(t00[i] * (1 - fx) + t01[i] * fx) * (1 - fy) + (t10[i] * (1 - fx) + t11[i] * fx) * fy
            for i in range(3)]


def albedo(scene: Scene, idx, uv, scale, footprint) -> list[jax.Array]:
    """Trilinear albedo rows [r, g, b]; footprint is the sample spacing on the surface (m)."""
    levels = scene.tex_offset.shape[1]
    lam = jnp.log2(jnp.maximum(footprint * scene.tex_size / scale, 1e-6))
    lam = jnp.clip(lam, 0.0, levels - 1.0)
    l0 = jnp.minimum(jnp.floor(lam).astype(jnp.int32), levels - 2)
    w = lam - l0
    s, t = uv[0] / scale, uv[1] / scale
    a, b = _fetch_level(scene, idx, s, t, l0), _fetch_level(scene, idx, s, t, l0 + 1)
    return [a[i] * (1 - w) + b[i] * w for i in range(3)]


def irradiance(scene: Scene, p_w, n_w) -> jax.Array:
    """Lambertian irradiance [S]: ambient + point lights with 1 / (1 + d^2) falloff."""
    irr = scene.ambient
    for j in range(scene.light_pos.shape[0]):
        L = [scene.light_pos[j, i] - p_w[i] for i in range(3)]
        d2 = L[0] * L[0] + L[1] * L[1] + L[2] * L[2]
        ndl = jnp.maximum(n_w[0] * L[0] + n_w[1] * L[1] + n_w[2] * L[2], 0.0)
        irr = irr + scene.light_power[j] * ndl * jax.lax.rsqrt(d2) / (1.0 + d2)
    return irr
