"""Reprojection residuals and their per-observation Jacobians (analytic and autodiff).

Residual of an observation: r = pi(K, R_cw X + t_cw) - uv, plus with a depth prior the virtual
right point r_3 = (u - bf / z) - (u_obs - bf / d) (ORB-SLAM's RGB-D stereo edge). Depth is
clamped at min_depth so points behind a camera give finite residuals and Jacobians.

Pose perturbation (both Jacobians): right perturbation of T_wc, T_wc <- T_wc exp(delta),
delta = (v, omega) in jaxlie's tangent order, expressed in the camera frame. Equivalently
T_cw <- exp(-delta) T_cw, so dp_c/d delta = [-I, [p_c]x] with p_c the camera-frame point.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jaxlie


def camera_from_world(T_wc: jax.Array) -> tuple[jax.Array, jax.Array]:
    """T_wc [..., 4, 4] -> (R_cw [..., 3, 3], t_cw [..., 3])."""
    R_cw = jnp.swapaxes(T_wc[..., :3, :3], -1, -2)
    t_cw = -jnp.einsum("...ij,...j->...i", R_cw, T_wc[..., :3, 3])
    return R_cw, t_cw


def _skew(w: jax.Array) -> jax.Array:
    """[..., 3] -> [..., 3, 3] cross-product matrix."""
    z = jnp.zeros_like(w[..., 0])
    return jnp.stack([jnp.stack([z, -w[..., 2], w[..., 1]], -1),
                      jnp.stack([w[..., 2], z, -w[..., 0]], -1),
                      jnp.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def se3_exp(delta: jax.Array) -> jax.Array:
    """exp of [..., 6] tangents (v, omega) -> [..., 4, 4]; equals jaxlie.SE3.exp.

    Closed-form Rodrigues written elementwise: on XLA CPU it compiles in a third of the time of
    the vmapped jaxlie exp (it sits inside every solver's loop body).
    """
    v, w = delta[..., :3], delta[..., 3:]
    th2 = jnp.sum(w * w, -1)
    small = th2 < 1e-8
    th2s = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(th2s)
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)[..., None, None]
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2s)[..., None, None]
    c = jnp.where(small, 1.0 / 6.0 - th2 / 120.0, (th - jnp.sin(th)) / (th2s * th))[..., None, None]
    eye = jnp.eye(3, dtype=delta.dtype)
    W, ww, t2 = _skew(w), w[..., :, None] * w[..., None, :], th2[..., None, None]
    R = (1.0 - b * t2) * eye + a * W + b * ww  # I + a W + b W^2 with W^2 = w w^T - th^2 I
    V = (1.0 - c * t2) * eye + b * W + c * ww
    t = jnp.sum(V * v[..., None, :], -1)
    bottom = jnp.broadcast_to(jnp.array([0, 0, 0, 1], delta.dtype), delta.shape[:-1] + (1, 4))
    return jnp.concatenate([jnp.concatenate([R, t[..., None]], -1), bottom], -2)


def retract(T_wc: jax.Array, delta: jax.Array) -> jax.Array:
    """T_wc [..., 4, 4] exp(delta [..., 6]) (right perturbation, camera frame)."""
    return T_wc @ se3_exp(delta.astype(T_wc.dtype))


def _residual(R_cw, t_cw, X, uv, K, depth, bf, min_depth):
    """Residual [..., R] and camera point [..., 3]; depth/bf None for the 2-row residual."""
    p = jnp.einsum("...ij,...j->...i", R_cw, X) + t_cw
    inv = 1.0 / jnp.maximum(p[..., 2], min_depth)
    u = K[..., 0, 0] * p[..., 0] * inv + K[..., 0, 2]
    v = K[..., 1, 1] * p[..., 1] * inv + K[..., 1, 2]
    rows = [u - uv[..., 0], v - uv[..., 1]]
    if depth is not None:
        inv_d = 1.0 / jnp.where(depth > 0, depth, 1.0)
        rows.append(jnp.where(depth > 0, rows[0] - bf * (inv - inv_d), 0.0))
    return jnp.stack(rows, -1), p


def residuals(R_cw, t_cw, X, uv, K, depth=None, bf=None, min_depth: float = 1e-3) -> jax.Array:
    """Per-observation residuals [O, R] (R = 2, or 3 with a depth prior); inputs gathered [O]."""
    return _residual(R_cw, t_cw, X, uv, K, depth, bf, min_depth)[0]


def analytic_jacobians(R_cw, t_cw, X, uv, K, depth=None, bf=None, min_depth: float = 1e-3):
    """(r [O, R], J_pose [O, R, 6], J_point [O, R, 3]) in closed form."""
    r, p = _residual(R_cw, t_cw, X, uv, K, depth, bf, min_depth)
    z = p[..., 2]
    inv = 1.0 / jnp.maximum(z, min_depth)
    active = (z > min_depth).astype(p.dtype)
    fx, fy = K[..., 0, 0], K[..., 1, 1]
    zero = jnp.zeros_like(z)
    du = jnp.stack([fx * inv, zero, -fx * p[..., 0] * inv * inv * active], -1)
    dv = jnp.stack([zero, fy * inv, -fy * p[..., 1] * inv * inv * active], -1)
    rows = [du, dv]
    if depth is not None:
        dz = jnp.stack([zero, zero, bf * inv * inv * active], -1)
        rows.append(jnp.where((depth > 0)[..., None], du + dz, 0.0))
    d_p = jnp.stack(rows, -2)  # [O, R, 3]
    J_pose = jnp.concatenate([-d_p, d_p @ _skew(p)], -1)
    J_point = d_p @ R_cw
    return r, J_pose, J_point


def autodiff_jacobians(R_cw, t_cw, X, uv, K, depth=None, bf=None, min_depth: float = 1e-3):
    """Same as analytic_jacobians, by forward-mode autodiff of the residual (vmapped)."""
    O = uv.shape[0]
    R_cw = jnp.broadcast_to(R_cw, (O, 3, 3))
    t_cw = jnp.broadcast_to(t_cw, (O, 3))
    K = jnp.broadcast_to(K, (O, 3, 3))
    with_depth = depth is not None
    d = depth if with_depth else jnp.zeros(O, uv.dtype)

    def one(R, t, x, z, k, di):
        def f(delta, x_):
            E = jaxlie.SE3.exp(-delta).as_matrix().astype(R.dtype)
            R2, t2 = E[:3, :3] @ R, E[:3, :3] @ t + E[:3, 3]
            return _residual(R2, t2, x_, z, k, di if with_depth else None, bf, min_depth)[0]

        zero = jnp.zeros(6, R.dtype)
        Jd, Jx = jax.jacfwd(f, argnums=(0, 1))(zero, x)
        return f(zero, x), Jd, Jx

    return jax.vmap(one)(R_cw, t_cw, X, uv, K, d)
