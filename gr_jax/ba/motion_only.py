"""Motion-only BA: one camera pose against fixed world points (tracking, every frame)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from gr_jax._checks import check_trailing
from gr_jax.ba import residuals as res
from gr_jax.ba.config import DEFAULT_CONFIG, BAConfig
from gr_jax.ba.lm import SolveInfo, levenberg_marquardt
from gr_jax.ba.problem import bucket_size
from gr_jax.ba.robust import robust_cost
from gr_jax.ba.schur import damp
from gr_jax.ba.solver import rmse_px


def _terms(T_wc, points, uv, K, depth, bf, config):
    R_cw, t_cw = res.camera_from_world(T_wc)
    use_depth = depth is not None and config.depth_weight > 0
    return (R_cw, t_cw, points, uv, K, depth if use_depth else None, bf if use_depth else None,
            config.min_depth)


def _information(T_wc, points, weight, mask, depth, config):
    R_cw, t_cw = res.camera_from_world(T_wc)
    z = points @ R_cw[2] + t_cw[2]
    valid = mask & (weight > 0) & (z > config.min_depth)
    w = jnp.where(valid, weight, 0.0)
    rows = [w, w]
    if depth is not None and config.depth_weight > 0:
        rows.append(w * (depth > 0) * config.depth_weight)
    return valid, jnp.stack(rows, -1)


def _prior_matrix(prior_info, dtype) -> jax.Array:
    """The centre prior's information as a [3, 3] matrix (a scalar: times the identity)."""
    p = jnp.asarray(prior_info, dtype)
    if p.shape == ():
        return p * jnp.eye(3, dtype=dtype)
    if p.shape != (3, 3):
        raise ValueError(f"prior_info: expected a scalar or [3, 3], got shape {p.shape}")
    return p


@functools.partial(jax.jit, static_argnames=("config",))
def translation_information(T_wc: jax.Array, points: jax.Array, uv: jax.Array, K: jax.Array,
                            weight: jax.Array | None = None, mask: jax.Array | None = None,
                            config: BAConfig = DEFAULT_CONFIG) -> jax.Array:
    """[3, 3] information the observations carry on the camera centre once the rotation is
    marginalised out (the Schur complement of the pose Hessian's translation block), in world
    axes, per squared world unit. Its small eigenvalues are the directions in which the
    translation is unobservable (a pure rotation, a distant or flat scene, a narrow view where
    a sideways step looks like a turn). Reprojection terms only, without robust weights."""
    O = uv.shape[0]
    weight = jnp.ones(O, uv.dtype) if weight is None else weight
    mask = jnp.ones(O, bool) if mask is None else mask
    _, info = _information(T_wc, points, weight, mask, None, config)
    jac = res.analytic_jacobians if config.jacobian == "analytic" else res.autodiff_jacobians
    _, J, _ = jac(*_terms(T_wc, points, uv, K, None, None, config))
    H = jnp.einsum("ori,orj->ij", J * info[..., None], J)
    Htt, Htr, Hrr = H[:3, :3], H[:3, 3:], H[3:, 3:]
    Hrr = Hrr + 1e-9 * (jnp.trace(Hrr) + 1.0) * jnp.eye(3, dtype=H.dtype)
    S = Htt - Htr @ jnp.linalg.solve(Hrr, Htr.T)
    S = 0.5 * (S + S.T)
    R = T_wc[:3, :3]  # the centre moves by R v: world information R S R^T
    return R @ S @ R.T


def motion_chi2(T_wc: jax.Array, points: jax.Array, uv: jax.Array, K: jax.Array,
                weight: jax.Array | None = None, depth: jax.Array | None = None,
                bf: jax.Array | None = None, config: BAConfig = DEFAULT_CONFIG) -> jax.Array:
    """[O] whitened squared error info * |r|^2 of each observation (for inlier tests)."""
    w = jnp.ones(uv.shape[:1], uv.dtype) if weight is None else weight
    d = None if depth is None else jnp.where(depth > 0, depth, 0.0)
    r = res.residuals(*_terms(T_wc, points, uv, K, d, bf, config))
    info = jnp.stack([w, w] + ([w * (d > 0) * config.depth_weight] if r.shape[-1] == 3
                               else []), -1)
    return jnp.sum(info * r * r, -1)


@functools.partial(jax.jit, static_argnames=("config",))
def motion_only(T_wc: jax.Array, points: jax.Array, uv: jax.Array, K: jax.Array,
                weight: jax.Array | None = None, mask: jax.Array | None = None,
                depth: jax.Array | None = None, bf: jax.Array | None = None,
                prior_center: jax.Array | None = None, prior_info: jax.Array | float = 0.0,
                config: BAConfig = DEFAULT_CONFIG) -> tuple[jax.Array, SolveInfo]:
    """Refine T_wc [4, 4] from world points [O, 3] seen at uv [O, 2] with K [3, 3].

    weight: [O] information; mask: [O] bool (padding); depth: [O] z-depth prior (virtual
    right point, with bf). Observations behind the camera at the start are masked.
    prior_center: [3] a Gaussian prior on the camera centre (e.g. from a motion model) with
    information prior_info: a scalar (isotropic, per squared world unit; 0: no prior) or a
    [3, 3] symmetric PSD matrix in world axes (e.g. only along weakly observed directions,
    see `translation_information`). It adds 0.5 * dc^T prior_info dc, dc = c - prior_center,
    to the cost (not robustified).
    """
    check_trailing("T_wc", T_wc, (4, 4))
    check_trailing("points", points, (3,))
    check_trailing("uv", uv, (2,))
    check_trailing("K", K, (3, 3))
    O = uv.shape[0]
    for name, a in (("points", points), ("weight", weight), ("mask", mask), ("depth", depth)):
        if a is not None and a.shape[0] != O:
            raise ValueError(f"{name}: expected {O} observations, got shape {a.shape}")
    weight = jnp.ones(O, uv.dtype) if weight is None else weight
    mask = jnp.ones(O, bool) if mask is None else mask
    if depth is not None:
        depth = jnp.where(jnp.isfinite(depth) & (depth > 0), depth, 0.0)
    valid, info = _information(T_wc, points, weight, mask, depth, config)
    live = info > 0
    jac = res.analytic_jacobians if config.jacobian == "analytic" else res.autodiff_jacobians
    c0 = T_wc[:3, 3] if prior_center is None else jnp.asarray(prior_center, T_wc.dtype)
    lam_c = _prior_matrix(prior_info if prior_center is not None else 0.0, T_wc.dtype)

    def cost_fn(T):
        r = res.residuals(*_terms(T, points, uv, K, depth, bf, config))
        dc = T[:3, 3] - c0
        return robust_cost(jnp.where(live, r, 0.0), info, config)[0] + \
            0.5 * dc @ lam_c @ dc

    def linearize(T):
        r, J, _ = jac(*_terms(T, points, uv, K, depth, bf, config))
        r = jnp.where(live, r, 0.0)
        w = robust_cost(r, info, config)[1]
        wJ = J * w[..., None]
        H = jnp.einsum("ori,orj->ij", wJ, J)
        g = jnp.einsum("ori,or->i", wJ, r)
        # the centre moves by R v under the right perturbation exp((v, omega)): J_c = [R, 0]
        R = T[:3, :3]
        H = H.at[:3, :3].add(R.T @ lam_c @ R)
        g = g.at[:3].add(R.T @ (lam_c @ (T[:3, 3] - c0)))
        return (H, g), jnp.max(jnp.abs(g))

    def solve_damped(system, lam):
        H, g = system
        active = jnp.trace(H) > 0
        Hd, D = damp(H[None], lam, active[None], config)
        step = jnp.where(active, jnp.linalg.solve(Hd[0], -g), 0.0)
        return step, 0.5 * (-jnp.sum(g * step) + lam * jnp.sum(D[0] * step * step))

    T, trace, it, cost0, cost, reason = levenberg_marquardt(
        T_wc, linearize, solve_damped, res.retract, cost_fn, config)
    r = res.residuals(*_terms(T, points, uv, K, depth, bf, config))
    return T, SolveInfo(trace, it, cost0, cost, rmse_px(r, valid), reason, jnp.sum(valid))


def pad_observations(points, uv, weight=None, depth=None, minimum: int = 64):
    """Pad [O] observation arrays to bucket_size(O) -> (points, uv, weight, mask, depth)."""
    O = uv.shape[0]
    n = bucket_size(O, minimum)
    pad = lambda a, fill=0.0: jnp.concatenate(
        [jnp.asarray(a), jnp.full((n - O,) + jnp.shape(a)[1:], fill, jnp.asarray(a).dtype)])
    w = jnp.ones(O, jnp.asarray(uv).dtype) if weight is None else weight
    mask = pad(jnp.ones(O, bool), False)
    return (pad(points), pad(uv), pad(w), mask, None if depth is None else pad(depth))
