"""Full bundle adjustment (cameras + points, Schur complement) and points-only refinement."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from gr_jax.ba import residuals as res
from gr_jax.ba.config import DEFAULT_CONFIG, BAConfig
from gr_jax.ba.lm import SolveInfo, levenberg_marquardt
from gr_jax.ba.problem import BAProblem
from gr_jax.ba.robust import robust_cost
from gr_jax.ba.schur import (
    build_system,
    grad_max,
    solve_points_only,
    solve_schur,
    solve_schur_dense,
)


def _gather(problem: BAProblem, T_wc, points, config: BAConfig):
    """Per-observation arguments of the residual kernels."""
    R_cw, t_cw = res.camera_from_world(T_wc)
    K = problem.K[problem.cam_idx] if problem.K.ndim == 3 else problem.K
    depth, bf = None, None
    if problem.has_depth and config.depth_weight > 0:
        depth = jnp.where(problem.depth_mask, problem.depth, 0.0)
        bf = problem.bf
    return (R_cw[problem.cam_idx], t_cw[problem.cam_idx], points[problem.pt_idx], problem.uv,
            K, depth, bf, config.min_depth)


def valid_observations(problem: BAProblem, config: BAConfig) -> jax.Array:
    """[O] observations that enter the cost: unmasked, positive weight, in front at the start."""
    R_cw, t_cw, X, *_ = _gather(problem, problem.T_wc, problem.points, config)
    z = jnp.einsum("oij,oj->oi", R_cw, X)[:, 2] + t_cw[:, 2]
    return problem.obs_mask & (problem.weight > 0) & (z > config.min_depth)


def information(problem: BAProblem, valid: jax.Array, config: BAConfig) -> jax.Array:
    """[O, R] per-component information; the depth row scaled by depth_weight."""
    w = jnp.where(valid, problem.weight, 0.0)
    rows = [w, w]
    if problem.has_depth and config.depth_weight > 0:
        rows.append(w * problem.depth_mask * config.depth_weight)
    return jnp.stack(rows, -1)


def rmse_px(r: jax.Array, valid: jax.Array) -> jax.Array:
    """RMSE of the (u, v) residual components of valid observations, in pixels."""
    n = jnp.sum(valid)
    sq = jnp.sum(jnp.where(valid[:, None], r[:, :2] ** 2, 0.0))
    return jnp.sqrt(sq / jnp.maximum(2 * n, 1))


def _residual_terms(problem, config, info, cam_free, pt_free):
    jac = res.analytic_jacobians if config.jacobian == "analytic" else res.autodiff_jacobians
    C, P = problem.T_wc.shape[0], problem.points.shape[0]
    live = info > 0

    def cost_fn(T_wc, points):
        r = res.residuals(*_gather(problem, T_wc, points, config))
        return robust_cost(jnp.where(live, r, 0.0), info, config)[0]

    def linearize(T_wc, points):
        r, Jc, Jp = jac(*_gather(problem, T_wc, points, config))
        r = jnp.where(live, r, 0.0)
        w = robust_cost(r, info, config)[1]
        Jc = Jc * cam_free[problem.cam_idx, None, None]
        Jp = Jp * pt_free[problem.pt_idx, None, None]
        system = build_system(problem.cam_idx, problem.pt_idx, C, P, r, Jc, Jp, w)
        return system, grad_max(system)

    return cost_fn, linearize


def _finish(problem, config, valid, T_wc, points, trace, it, cost0, cost, reason):
    T_wc = jnp.where(problem.fixed_cam[:, None, None], problem.T_wc, T_wc)
    points = jnp.where(problem.fixed_point[:, None], problem.points, points)
    r = res.residuals(*_gather(problem, T_wc, points, config))
    info = SolveInfo(trace, it, cost0, cost, rmse_px(r, valid), reason, jnp.sum(valid))
    return problem.replace(T_wc=T_wc, points=points), info


@functools.partial(jax.jit, static_argnames=("config", "pixels_only"))
def observation_chi2(problem: BAProblem, config: BAConfig = DEFAULT_CONFIG,
                     pixels_only: bool = False) -> tuple[jax.Array, jax.Array]:
    """(chi2 [O], z [O]): whitened squared error (information x px^2, the depth row included
    unless pixels_only) and camera-frame depth of every observation at the current estimate,
    for outlier culling."""
    args = _gather(problem, problem.T_wc, problem.points, config)
    r = res.residuals(*args)
    z = jnp.einsum("oij,oj->oi", args[0], args[2])[:, 2] + args[1][:, 2]
    info = information(problem, problem.obs_mask, config)
    e = info * r * r
    return jnp.sum(e[:, :2] if pixels_only else e, -1), z


@functools.partial(jax.jit, static_argnames=("config",))
def solve(problem: BAProblem, config: BAConfig = DEFAULT_CONFIG) -> tuple[BAProblem, SolveInfo]:
    """Levenberg-Marquardt over free cameras and points; fixed ones come back bit-identical.
    The reduced camera system is formed as `problem.schur` says (make_problem's choice)."""
    if problem.schur not in ("pairs", "dense"):  # static: checked once per trace
        raise ValueError(f"BAProblem.schur: expected 'pairs' or 'dense' (make_problem resolves "
                         f"'auto'), got {problem.schur!r}")
    valid = valid_observations(problem, config)
    info = information(problem, valid, config)
    cost_fn, linearize = _residual_terms(problem, config, info, ~problem.fixed_cam,
                                         ~problem.fixed_point)

    def solve_damped(system, lam):
        if problem.schur == "dense":
            return solve_schur_dense(system, lam, problem.cam_idx, problem.pt_idx, config)
        return solve_schur(system, lam, problem.cam_idx, problem.pt_idx, problem.pair_a,
                           problem.pair_b, problem.pair_mask, config)

    def retract(params, step):
        return res.retract(params[0], step[0]), params[1] + step[1]

    (T_wc, points), *out = levenberg_marquardt(
        (problem.T_wc, problem.points), lambda p: linearize(*p), solve_damped, retract,
        lambda p: cost_fn(*p), config)
    return _finish(problem, config, valid, T_wc, points, *out)


@functools.partial(jax.jit, static_argnames=("config",))
def solve_points(problem: BAProblem, config: BAConfig = DEFAULT_CONFIG
                 ) -> tuple[BAProblem, SolveInfo]:
    """Points-only refinement: every camera held, each free point solved by its 3x3 block."""
    valid = valid_observations(problem, config)
    info = information(problem, valid, config)
    cam_free = jnp.zeros_like(problem.fixed_cam)
    cost_fn, linearize = _residual_terms(problem, config, info, cam_free, ~problem.fixed_point)
    points, *out = levenberg_marquardt(
        problem.points, lambda X: linearize(problem.T_wc, X),
        lambda system, lam: solve_points_only(system, lam, config),
        lambda X, step: X + step, lambda X: cost_fn(problem.T_wc, X), config)
    return _finish(problem, config, valid, problem.T_wc, points, *out)
