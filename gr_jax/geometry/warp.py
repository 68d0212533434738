"""Differentiable view synthesis: inverse warp, depth transform (paper Eq. 5), sparse projection.

Invalid depth (0, negative, non-finite) is replaced by a safe value before any division and
masked out, so neither outputs nor gradients ever contain NaN.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax._checks import check_rank, check_same, check_trailing
from gr_jax.geometry.camera import EPS_DEPTH, Intrinsics, backproject, project


def valid_depth(depth: jax.Array) -> jax.Array:
    """Mask of usable depth: finite and > 0."""
    return jnp.isfinite(depth) & (depth > EPS_DEPTH)


def safe_depth(depth: jax.Array) -> jax.Array:
    """Depth with invalid entries replaced by 1 (gradient-safe; always pair with valid_depth)."""
    return jnp.where(valid_depth(depth), depth, 1.0)


def _batched_K(K, batch: int) -> jax.Array:
    K = K.K if isinstance(K, Intrinsics) else jnp.asarray(K)
    check_trailing("K", K, (3, 3))
    if K.ndim == 2:
        K = jnp.broadcast_to(K, (batch, 3, 3))
    if K.shape[0] != batch:
        raise ValueError(f"K: batch {K.shape[0]} does not match images batch {batch}")
    return K


def bilinear_sample(image: jax.Array, uv: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Sample image [H, W, C] at pixel coords uv [..., 2] -> ([..., C], inside mask [...])."""
    H, W = image.shape[:2]
    u, v = uv[..., 0], uv[..., 1]
    tol = 1e-3  # absorbs round-off at the border pixels
    inside = (u >= -tol) & (u <= W - 1 + tol) & (v >= -tol) & (v <= H - 1 + tol)
    inside = inside & jnp.isfinite(u) & jnp.isfinite(v)
    u = jnp.clip(jnp.where(inside, u, 0.0), 0.0, W - 1.0)
    v = jnp.clip(jnp.where(inside, v, 0.0), 0.0, H - 1.0)
    u0 = jnp.clip(jnp.floor(u), 0, W - 2).astype(jnp.int32)
    v0 = jnp.clip(jnp.floor(v), 0, H - 2).astype(jnp.int32)
    du = (u - u0)[..., None]
    dv = (v - v0)[..., None]
    flat = image.reshape(H * W, -1)
    at = lambda vv, uu: flat[vv * W + uu]
    top = at(v0, u0) * (1 - du) + at(v0, u0 + 1) * du
    bottom = at(v0 + 1, u0) * (1 - du) + at(v0 + 1, u0 + 1) * du
    return top * (1 - dv) + bottom * dv, inside


def _check_warp_args(src: jax.Array, tgt_depth: jax.Array, T_src_tgt: jax.Array, name: str):
    check_rank(name, src, (3, 4) if name == "src_depth" else (4,))
    check_rank("tgt_depth", tgt_depth, (3,))
    check_same((f"{name} [B, H, W]", "tgt_depth"), src.shape[:3], tgt_depth.shape)
    check_trailing("T_src_tgt", T_src_tgt, (4, 4))
    if T_src_tgt.shape != (tgt_depth.shape[0], 4, 4):
        raise ValueError(f"T_src_tgt: expected {(tgt_depth.shape[0], 4, 4)}, "
                         f"got {tuple(T_src_tgt.shape)}")


def _target_in_source(tgt_depth, T_src_tgt, K):
    """Target pixels -> (source pixel coords [B,H,W,2], source z [B,H,W], valid [B,H,W])."""
    ok = valid_depth(tgt_depth)
    pts = backproject(safe_depth(tgt_depth), K)
    R, t = T_src_tgt[:, None, None, :3, :3], T_src_tgt[:, None, None, :3, 3]
    pts_src = jnp.einsum("bhwij,bhwj->bhwi", R, pts) + t
    uv, z = project(pts_src, K)
    return uv, z, ok & (z > EPS_DEPTH)


def inverse_warp(src_image: jax.Array, tgt_depth: jax.Array, T_src_tgt: jax.Array,
                 K) -> tuple[jax.Array, jax.Array]:
    """Synthesize the target view from the source: I_{src->tgt}.

    src_image: [B, H, W, C]; tgt_depth: [B, H, W]; T_src_tgt: [B, 4, 4]; K: [3, 3] | [B, 3, 3].
    Returns (warped [B, H, W, C] zero where invalid, valid [B, H, W] bool): valid excludes
    invalid target depth, points behind the source camera and out-of-view pixels.
    """
    _check_warp_args(src_image, tgt_depth, T_src_tgt, "src_image")
    K = _batched_K(K, src_image.shape[0])
    uv, _, ok = _target_in_source(tgt_depth, T_src_tgt, K)
    warped, inside = jax.vmap(bilinear_sample)(src_image, uv)
    valid = ok & inside
    return jnp.where(valid[..., None], warped, 0.0), valid


def transform_depth(src_depth: jax.Array, tgt_depth: jax.Array, T_src_tgt: jax.Array,
                    K) -> tuple[jax.Array, jax.Array]:
    """The source depth map seen from the target camera: D~_tgt (paper Eq. 5).

    Each target pixel is projected into the source with tgt_depth; the source depth sampled
    there is back-projected and moved into the target frame, giving its target z. Inverse
    depth is interpolated (affine over a plane, so exact on planar surfaces).
    src_depth, tgt_depth: [B, H, W]; returns (D~ [B, H, W], valid [B, H, W]).
    """
    _check_warp_args(src_depth, tgt_depth, T_src_tgt, "src_depth")
    K = _batched_K(K, src_depth.shape[0])
    uv, _, ok = _target_in_source(tgt_depth, T_src_tgt, K)
    src_ok = valid_depth(src_depth)
    inv = jnp.where(src_ok, 1.0 / safe_depth(src_depth), 0.0)
    stacked = jnp.stack([inv, src_ok.astype(inv.dtype)], axis=-1)
    sampled, inside = jax.vmap(bilinear_sample)(stacked, uv)
    inv_s, frac_ok = sampled[..., 0], sampled[..., 1]
    good = ok & inside & (frac_ok > 1.0 - 1e-4) & (inv_s > 0)
    d_s = 1.0 / jnp.where(good, inv_s, 1.0)
    Kinv = jnp.linalg.inv(K)
    rays = jnp.concatenate([uv, jnp.ones_like(uv[..., :1])], axis=-1)
    pts_src = jnp.einsum("bij,bhwj->bhwi", Kinv, rays) * d_s[..., None]
    R, t = T_src_tgt[:, None, None, :3, :3], T_src_tgt[:, None, None, :3, 3]
    z_tgt = jnp.einsum("bhwji,bhwj->bhwi", R, pts_src - t)[..., 2]
    good = good & (z_tgt > EPS_DEPTH)
    return jnp.where(good, z_tgt, 0.0), good


def project_points(points_w: jax.Array, T_cw: jax.Array, K, height: int,
                   width: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Project world points [..., N, 3] with T_cw [..., 4, 4] -> (uv [..., N, 2], depth [..., N],
    in_view [..., N]); in_view needs depth > 0 and the pixel inside the image."""
    check_trailing("points_w", points_w, (3,))
    check_trailing("T_cw", T_cw, (4, 4))
    R, t = T_cw[..., None, :3, :3], T_cw[..., None, :3, 3]
    pts = jnp.einsum("...nij,...nj->...ni", R, points_w) + t
    K = K.K if isinstance(K, Intrinsics) else jnp.asarray(K)
    uv, z = project(pts, K[..., None, :, :] if K.ndim > 2 else K)
    inside = (uv[..., 0] >= 0) & (uv[..., 0] <= width - 1) & (uv[..., 1] >= 0)
    inside = inside & (uv[..., 1] <= height - 1)
    return uv, z, inside & (z > EPS_DEPTH) & jnp.all(jnp.isfinite(points_w), axis=-1)
