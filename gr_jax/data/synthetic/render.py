"""Pure jitted ray caster: scene + intrinsics + T_wc -> RGB, metric z-depth, normals, primitive id.

Rays are cast on a half-pixel grid: per pixel the samples at offsets {-1/2, 0, 1/2}^2. The
centre sample gives depth, normal and primitive id exactly at the pixel centre; colour is the
trapezoid-rule integral over the pixel footprint (weights 1/4, 1/2, 1/4 per axis), so edges and
textures are area-sampled as a sensor does, and textures are trilinearly filtered from mip
chains at the sample spacing. Ray directions have camera z = 1, so the ray parameter is z-depth.

Speed (CPU): the image is cut into tiles of TILE pixels (samples on tile borders are cast by
both neighbours); each tile tests all room planes but only the K nearest boxes, cylinders and
spheres whose bounding spheres meet the tile's view cone. A frame where some tile has more
candidates than slots is rendered with every primitive in every tile instead (same result).
Work is laid out rays-last and unrolled over primitives so XLA fuses it into a few loops.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax._checks import check_trailing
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
SLOTS = {BOX: 6, CYLINDER: 2, SPHERE: 2}  # candidate primitives per tile and kind
TILES_PER_STEP = 32  # tiles rendered per loop step (cache-sized work)
_INF = jnp.inf


def _rows(x: jax.Array) -> list[jax.Array]:
    return [x[..., i] for i in range(x.shape[-1])]


def _tile_directions(intr: Intrinsics, ny: int, nx: int) -> jax.Array:
    """[ny * nx, 3, S] camera rays (z = 1) of each tile's (2h+1) x (2w+1) sample grid."""
    th, tw = TILE
    v = (jnp.arange(ny) * th)[:, None] - 0.5 + 0.5 * jnp.arange(2 * th + 1)
    u = (jnp.arange(nx) * tw)[:, None] - 0.5 + 0.5 * jnp.arange(2 * tw + 1)
    y = (v.astype(jnp.float32) - intr.cy) / intr.fy
    x = (u.astype(jnp.float32) - intr.cx) / intr.fx
    shape = (ny, nx, 2 * th + 1, 2 * tw + 1)
    xx = jnp.broadcast_to(x[None, :, None, :], shape)
    yy = jnp.broadcast_to(y[:, None, :, None], shape)
    d = jnp.stack([xx, yy, jnp.ones(shape, jnp.float32)], axis=2)
    return d.reshape(ny * nx, 3, -1)


def _frame_params(scene: Scene, R_wc: jax.Array, origin: jax.Array) -> dict[str, jax.Array]:
    """Per-primitive constants of this view, all in camera-ray terms."""
    sl = lambda k: slice(KIND_START[k], KIND_START[k] + KIND_COUNT[k])
    n = scene.rot[sl(PLANE), :, 2]
    p = {"plane_n": n @ R_wc, "plane_num": jnp.sum(n * (scene.center[sl(PLANE)] - origin), -1)}
    rb = scene.rot[sl(BOX)]
    p["box_G"] = jnp.einsum("bji,jk->bik", rb, R_wc)  # camera dir -> box-local dir
    o_l = jnp.einsum("bji,bj->bi", rb, origin - scene.center[sl(BOX)])
    half = scene.size[sl(BOX)]
    p["box_lo"], p["box_hi"] = -half - o_l, half - o_l
    p["cyl_oc"] = origin - scene.center[sl(CYLINDER)]
    p["cyl_rh"] = scene.size[sl(CYLINDER)][:, ::2]
    oc = origin - scene.center[sl(SPHERE)]
    p["sph_oc"] = oc @ R_wc
    p["sph_c"] = jnp.sum(oc * oc, -1) - scene.size[sl(SPHERE), 0] ** 2
    return p


def _bounds(scene: Scene) -> jax.Array:
    """[P] bounding-sphere radius of each primitive (planes: unused)."""
    s = scene.size
    return jnp.where(jnp.arange(s.shape[0]) >= KIND_START[SPHERE], s[:, 0],
                     jnp.sqrt(jnp.sum(s * s, -1)))


def _candidates(scene: Scene, R_wc, origin, dirs: jax.Array, slots: dict[int, int]):
    """Per tile and kind the nearest `slots[kind]` primitives meeting the tile cone.

    Returns ({kind: (index [T, K] within kind, valid [T, K])}, overflow scalar bool).
    """
    corners = dirs[:, :, jnp.array([0, 2 * TILE[1], -2 * TILE[1] - 1, -1])]
    corners = corners / jnp.linalg.norm(corners, axis=1, keepdims=True)
    axis = jnp.sum(corners, axis=2)
    axis = axis / jnp.linalg.norm(axis, axis=1, keepdims=True)
    half = jnp.arccos(jnp.clip(jnp.min(jnp.einsum("tc,tcj->tj", axis, corners), 1), -1, 1))
    v = (scene.center - origin) @ R_wc
    dist = jnp.linalg.norm(v, axis=-1)
    rho = _bounds(scene)
    ang = jnp.arccos(jnp.clip((axis @ v.T) / jnp.maximum(dist, 1e-6), -1, 1))
    reach = jnp.arcsin(jnp.clip(rho / jnp.maximum(dist, 1e-6), 0, 1))
    hit = ((dist <= rho) | (ang <= half[:, None] + reach + 1e-3)) & scene.active
    out, overflow = {}, jnp.asarray(False)
    for kind, k in slots.items():
        sl = slice(KIND_START[kind], KIND_START[kind] + KIND_COUNT[kind])
        h = hit[:, sl]
        score = jnp.where(h, -dist[sl], -_INF)
        _, idx = jax.lax.top_k(score, k)
        out[kind] = (idx, jnp.take_along_axis(h, idx, axis=1))
        overflow = overflow | jnp.any(jnp.sum(h, axis=1) > k)
    return out, overflow


def _trace_tile(p: dict, cand: dict, d: jax.Array, R_wc: jax.Array):
    """Nearest hit of rays d [3, S]: (t [S] z-depth or inf, global primitive index [S])."""
    dx, dy, dz = d[0], d[1], d[2]
    best = jnp.full(dx.shape, _INF)
    best_i = jnp.full(dx.shape, -1, jnp.int32)

    def keep(best, best_i, t, ok, i):
        t = jnp.where(ok & (t > 0), t, _INF)
        closer = t < best
        return jnp.where(closer, t, best), jnp.where(closer, i, best_i)

    dot = lambda w: w[..., 0] * dx + w[..., 1] * dy + w[..., 2] * dz
    for j in range(KIND_COUNT[PLANE]):
        den = dot(p["plane_n"][j])
        best, best_i = keep(best, best_i, p["plane_num"][j] / den, den < 0, j)
    idx, valid = cand[BOX]
    for s in range(idx.shape[0]):
        b = idx[s]
        G, lo, hi = p["box_G"][b], p["box_lo"][b], p["box_hi"][b]
        t_near, t_far = None, None
        for a in range(3):
            inv = 1.0 / dot(G[..., a, :])
            t1, t2 = lo[..., a] * inv, hi[..., a] * inv
            n1, f1 = jnp.minimum(t1, t2), jnp.maximum(t1, t2)
            t_near = n1 if t_near is None else jnp.maximum(t_near, n1)
            t_far = f1 if t_far is None else jnp.minimum(t_far, f1)
        best, best_i = keep(best, best_i, t_near, (t_far >= t_near) & valid[s],
                            KIND_START[BOX] + b)
    wx, wy, wz = (dot(R_wc[i]) for i in range(3))
    idx, valid = cand[CYLINDER]
    for s in range(idx.shape[0]):
        c = idx[s]
        (ox, oy, oz), (r, hz) = _rows(p["cyl_oc"][c]), _rows(p["cyl_rh"][c])
        a = wx * wx + wy * wy
        b = wx * ox + wy * oy
        disc = b * b - a * (ox * ox + oy * oy - r * r)
        t_side = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / a
        side_ok = (disc >= 0) & (jnp.abs(oz + t_side * wz) <= hz)
        t_cap = (jnp.where(oz > 0, hz, -hz) - oz) / wz
        cx, cy = ox + t_cap * wx, oy + t_cap * wy
        cap_ok = (cx * cx + cy * cy <= r * r) & (jnp.abs(oz) > hz)
        t = jnp.minimum(jnp.where(side_ok & (t_side > 0), t_side, _INF),
                        jnp.where(cap_ok & (t_cap > 0), t_cap, _INF))
        best, best_i = keep(best, best_i, t, valid[s], KIND_START[CYLINDER] + c)
    idx, valid = cand[SPHERE]
    a = dx * dx + dy * dy + dz * dz
    for s in range(idx.shape[0]):
        c = idx[s]
        b = dot(p["sph_oc"][c])
        disc = b * b - a * p["sph_c"][c]
        t = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / a
        best, best_i = keep(best, best_i, t, (disc >= 0) & valid[s], KIND_START[SPHERE] + c)
    return best, best_i


def _select(kind, options):
    out = options[-1]
    for k in range(len(options) - 2, -1, -1):
        out = jnp.where(kind == k, options[k], out)
    return out


def _surface(scene: Scene, idx: jax.Array, p_w: list[jax.Array]):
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
    n_sph = [lx / sx, ly / sx, lz / sx]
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


def _fetch_level(scene: Scene, idx, s, t, level) -> jax.Array:
    """Bilinear texel lookup [S, 3] at tile coordinates (s, t) on mip `level` [S]."""
    n = jnp.right_shift(scene.tex_size, level)
    nf = n.astype(jnp.float32)
    x, y = s * nf - 0.5, t * nf - 0.5
    x0, y0 = jnp.floor(x), jnp.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    x0, y0 = x0.astype(jnp.int32), y0.astype(jnp.int32)
    off = scene.tex_offset[idx, level]
    rows = (off + _mirror(y0, n) * n, off + _mirror(y0 + 1, n) * n)
    cols = (_mirror(x0, n), _mirror(x0 + 1, n))
    at = lambda r, c: scene.texels[rows[r] + cols[c]].astype(jnp.float32) * (1.0 / 65535.0)
    top = at(0, 0) * (1 - fx) + at(0, 1) * fx
    bottom = at(1, 0) * (1 - fx) + at(1, 1) * fx
    return top * (1 - fy) + bottom * fy


def _albedo(scene: Scene, idx, uv, scale, footprint) -> jax.Array:
    """Trilinear albedo [S, 3]; footprint [S] is the sample spacing on the surface in metres."""
    levels = scene.tex_offset.shape[1]
    lam = jnp.log2(jnp.maximum(footprint * scene.tex_size / scale, 1e-6))
    lam = jnp.clip(lam, 0.0, levels - 1.0)
    l0 = jnp.minimum(jnp.floor(lam).astype(jnp.int32), levels - 2)
    w = (lam - l0)[..., None]
    s, t = uv[0] / scale, uv[1] / scale
    return (_fetch_level(scene, idx, s, t, l0) * (1 - w)
            + _fetch_level(scene, idx, s, t, l0 + 1) * w)


def _irradiance(scene: Scene, p_w, n_w) -> jax.Array:
    """Lambertian irradiance [S]: ambient + point lights with 1 / (1 + d^2) falloff."""
    irr = scene.ambient
    for j in range(scene.light_pos.shape[0]):
        L = [scene.light_pos[j, i] - p_w[i] for i in range(3)]
        d2 = L[0] * L[0] + L[1] * L[1] + L[2] * L[2]
        ndl = jnp.maximum(n_w[0] * L[0] + n_w[1] * L[1] + n_w[2] * L[2], 0.0)
        irr = irr + scene.light_power[j] * ndl * jax.lax.rsqrt(d2) / (1.0 + d2)
    return irr


def _trapezoid(x: jax.Array, axis: int) -> jax.Array:
    n = (x.shape[axis] - 1) // 2
    take = lambda start: jax.lax.slice_in_dim(x, start, start + 2 * n - 1, stride=2, axis=axis)
    return 0.25 * take(0) + 0.5 * take(1) + 0.25 * take(2)


def _stage(fn, *xs):
    """lax.map over tile groups: a loop boundary, so XLA cannot fuse (and so recompute) one
    stage into the consumers of the next (CPU XLA drops optimization barriers)."""
    return jax.lax.map(lambda a: fn(*a), xs)


def _geometry(scene: Scene, R_wc, origin, fx, d, t, idx):
    """Stage 2 on tiles [G, S]: world hit points, normals, uv, tile scale, texture footprint."""
    d_w = [R_wc[i, 0] * d[0] + R_wc[i, 1] * d[1] + R_wc[i, 2] * d[2] for i in range(3)]
    p_w = [origin[i] + t * d_w[i] for i in range(3)]
    n_w, uv, scale = _surface(scene, jnp.maximum(idx, 0), p_w)
    ray2 = d_w[0] * d_w[0] + d_w[1] * d_w[1] + d_w[2] * d_w[2]
    cos = jnp.abs(n_w[0] * d_w[0] + n_w[1] * d_w[1] + n_w[2] * d_w[2]) * jax.lax.rsqrt(ray2)
    footprint = 0.5 * t / fx * jax.lax.rsqrt(jnp.maximum(cos, 0.05))
    return jnp.stack(p_w), jnp.stack(n_w), jnp.stack(uv), scale, footprint


def _colour(scene: Scene, idx, p_w, n_w, uv, scale, footprint):
    """Stage 3 on tiles [G, S]: shaded colour [G, S, 3] of every sample (0 where nothing is hit)."""
    idx_safe = jnp.maximum(idx, 0)
    irr = _irradiance(scene, list(p_w), list(n_w))
    colour = _albedo(scene, idx_safe, list(uv), scale, footprint) * irr[..., None]
    return jnp.where((idx >= 0)[..., None], jnp.clip(colour, 0.0, 1.0), 0.0)


def _render_one(scene: Scene, intr: Intrinsics, T_wc: jax.Array) -> dict[str, jax.Array]:
    th, tw = TILE
    ny, nx = -(-intr.height // th), -(-intr.width // tw)
    n_tiles = ny * nx
    steps = -(-n_tiles // TILES_PER_STEP)
    R_wc, origin = T_wc[:3, :3], T_wc[:3, 3]
    dirs = _tile_directions(intr, ny, nx)
    dirs = jnp.concatenate([dirs, jnp.ones((steps * TILES_PER_STEP - n_tiles,) + dirs.shape[1:],
                                           dirs.dtype)])
    p = _frame_params(scene, R_wc, origin)
    groups = lambda a: a.reshape(steps, -1, *a.shape[1:])
    d = jnp.moveaxis(groups(dirs), 2, 1)  # [steps, 3, G, S]

    def trace(slots: dict[int, int]):
        def go(_):
            cand, _ = _candidates(scene, R_wc, origin, dirs, slots)
            cand = {k: (jnp.moveaxis(groups(i), 2, 1)[..., None],
                        jnp.moveaxis(groups(v), 2, 1)[..., None]) for k, (i, v) in cand.items()}
            return _stage(lambda dd, c: _trace_tile(p, c, dd, R_wc), d, cand)
        return go

    _, overflow = _candidates(scene, R_wc, origin, dirs, SLOTS)
    full = {k: KIND_COUNT[k] for k in SLOTS}
    t, idx = jax.lax.cond(overflow, trace(full), trace(SLOTS), None)
    t = jnp.where(idx >= 0, t, 0.0)
    geo = _stage(lambda dd, tt, ii: _geometry(scene, R_wc, origin, intr.fx, dd, tt, ii), d, t, idx)
    colour = _stage(lambda ii, *g: _colour(scene, ii, *g), idx, *geo)
    th2, tw2 = 2 * th + 1, 2 * tw + 1
    grid = lambda a: a.reshape(-1, th2, tw2, *a.shape[3:])
    centre = lambda a: grid(a)[:, 1::2, 1::2]
    n_c = centre(jnp.moveaxis(geo[1], 1, -1)) @ R_wc
    tiles = dict(rgb=_trapezoid(_trapezoid(grid(colour), 1), 2), depth=centre(t),
                 normal=n_c, prim_id=centre(idx).astype(jnp.int32))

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
