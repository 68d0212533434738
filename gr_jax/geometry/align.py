"""Scale and rigid/similarity alignment: LS scale (paper Eq. 1), median scale, Umeyama."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax._checks import check_same, check_trailing


def ls_scale(d_cnn: jax.Array, d_slam: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """s = argmin_s sum_x (d_cnn(x) - s * d_slam(x))^2 over the mask (paper Eq. 1)."""
    check_same(("d_cnn", "d_slam"), jnp.shape(d_cnn), jnp.shape(d_slam))
    ok = jnp.isfinite(d_cnn) & jnp.isfinite(d_slam) & (d_slam > 0)
    if mask is not None:
        ok = ok & mask
    a = jnp.where(ok, d_cnn, 0.0)
    b = jnp.where(ok, d_slam, 0.0)
    return jnp.sum(a * b) / jnp.maximum(jnp.sum(b * b), 1e-12)


def median_scale(pred: jax.Array, gt: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """median(gt) / median(pred) over valid pixels, so that scale * pred matches gt."""
    check_same(("pred", "gt"), jnp.shape(pred), jnp.shape(gt))
    ok = jnp.isfinite(pred) & jnp.isfinite(gt) & (gt > 0) & (pred > 0)
    if mask is not None:
        ok = ok & mask
    med_gt = jnp.nanmedian(jnp.where(ok, gt, jnp.nan))
    med_pred = jnp.nanmedian(jnp.where(ok, pred, jnp.nan))
    return jnp.where(jnp.any(ok), med_gt / med_pred, 1.0)


def umeyama(src: jax.Array, dst: jax.Array, with_scale: bool = True,
            weights: jax.Array | None = None) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(s, R, t) minimizing sum w ||dst - (s R src + t)||^2; src, dst: [N, 3].

    with_scale=False gives the SE3 solution (s = 1). Umeyama, PAMI 1991.
    """
    check_trailing("src", src, (3,))
    check_same(("src", "dst"), jnp.shape(src), jnp.shape(dst))
    w = jnp.ones(src.shape[0], src.dtype) if weights is None else weights.astype(src.dtype)
    w = w / jnp.sum(w)
    mu_s = w @ src
    mu_d = w @ dst
    xs, xd = src - mu_s, dst - mu_d
    cov = (xd * w[:, None]).T @ xs
    U, S, Vt = jnp.linalg.svd(cov)
    d = jnp.sign(jnp.linalg.det(U) * jnp.linalg.det(Vt))
    D = jnp.array([1.0, 1.0, 0.0], src.dtype) + jnp.array([0.0, 0.0, 1.0], src.dtype) * d
    R = (U * D) @ Vt
    var_s = jnp.sum(w * jnp.sum(xs * xs, axis=1))
    s = jnp.sum(S * D) / var_s if with_scale else jnp.asarray(1.0, src.dtype)
    t = mu_d - s * R @ mu_s
    return s, R, t


def sim3_matrix(s: jax.Array, R: jax.Array, t: jax.Array) -> jax.Array:
    """4x4 similarity [[s R, t], [0, 1]]."""
    top = jnp.concatenate([s * R, t[:, None]], axis=1)
    return jnp.concatenate([top, jnp.array([[0.0, 0.0, 0.0, 1.0]], R.dtype)], axis=0)


def apply_sim3(s: jax.Array, R: jax.Array, t: jax.Array, T_wc: jax.Array) -> jax.Array:
    """Move poses [..., 4, 4] by a similarity: rotation R R_wc, position s R p + t."""
    Rn = R @ T_wc[..., :3, :3]
    pn = jnp.einsum("ij,...j->...i", s * R, T_wc[..., :3, 3]) + t
    top = jnp.concatenate([Rn, pn[..., None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], T_wc.dtype),
                              T_wc.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)
