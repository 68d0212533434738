"""A generic Levenberg-Marquardt loop inside `lax.while_loop`, and the solve summary pytree.

The problem plugs in pure functions: `linearize(params) -> (system, max |gradient|)`,
`solve_damped(system, lam) -> (step, predicted_decrease)`,
`retract(params, step)` and `cost(params)`. Damping is Nielsen's: accept when the gain ratio exceeds
min_relative_decrease and scale lam by max(1/3, 1 - (2 rho - 1)^3), else lam *= nu, nu *= 2.
Every trial (accepted or rejected) is one iteration.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from gr_jax.ba.config import BAConfig

REASONS = ("running", "function_tolerance", "parameter_tolerance", "gradient_tolerance",
           "max_iterations", "damping_limit")
RUNNING, FUNCTION_TOL, PARAMETER_TOL, GRADIENT_TOL, MAX_ITERATIONS, DAMPING_LIMIT = range(6)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SolveInfo:
    """Summary of one solve; cost_trace[k] is the cost after iteration k (final value after)."""

    cost_trace: jax.Array  # [max_iterations + 1]
    iterations: jax.Array  # [] int
    initial_cost: jax.Array  # []
    final_cost: jax.Array  # []
    final_rmse_px: jax.Array  # [] RMSE of the valid reprojection residual components
    reason: jax.Array  # [] int index into REASONS
    num_valid: jax.Array  # [] observations that entered the cost

    def summary(self) -> dict[str, Any]:
        """Host-side dict with the trace cut at `iterations` and the reason as a string."""
        n = int(self.iterations)
        return dict(iterations=n, initial_cost=float(self.initial_cost),
                    final_cost=float(self.final_cost), final_rmse_px=float(self.final_rmse_px),
                    reason=REASONS[int(self.reason)], num_valid=int(self.num_valid),
                    cost_trace=[float(c) for c in self.cost_trace[: n + 1]])


def _norm(tree) -> jax.Array:
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree_util.tree_leaves(tree)))


def levenberg_marquardt(params, linearize: Callable, solve_damped: Callable,
                        retract: Callable, cost_fn: Callable, config: BAConfig):
    """Minimise from params -> (params, cost_trace, iterations, initial cost, final cost, reason).

    The system is (re)linearised at the top of the iteration after an accepted step, so the
    linearisation is traced once (XLA compile time on CPU grows with every copy).
    """
    cost0 = cost_fn(params)
    dtype = cost0.dtype
    lin0 = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype),
                                  jax.eval_shape(linearize, params))
    trace = jnp.full((config.max_iterations + 1,), cost0)
    state = (params, lin0, jnp.asarray(True), cost0, jnp.asarray(config.initial_damping, dtype),
             jnp.asarray(2.0, dtype), jnp.int32(0), jnp.int32(RUNNING), trace)

    def body(state):
        params, lin, stale, cost, lam, nu, it, _, trace = state
        lin = jax.lax.cond(stale, lambda: linearize(params), lambda: lin)
        system, gmax = lin
        converged = gmax <= config.gradient_tolerance
        step, pred = solve_damped(system, lam)
        small = _norm(step) <= config.parameter_tolerance * (_norm(params)
                                                             + config.parameter_tolerance)
        candidate = retract(params, step)
        new_cost = cost_fn(candidate)
        finite = jnp.isfinite(new_cost) & jnp.isfinite(pred) & jnp.isfinite(_norm(step))
        gain = (cost - new_cost) / jnp.where(pred > 0, pred, 1.0)
        accept = finite & (pred > 0) & (gain > config.min_relative_decrease) & ~small & ~converged
        params = jax.tree_util.tree_map(lambda a, b: jnp.where(accept, a, b), candidate, params)
        flat = accept & (cost - new_cost <= config.function_tolerance * cost)
        cost = jnp.where(accept, new_cost, cost)
        factor = jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
        lam = jnp.where(accept, jnp.maximum(lam * factor, config.min_damping), lam * nu)
        nu = jnp.where(accept, 2.0, 2.0 * nu)
        it = it + jnp.where(converged, 0, 1)
        reason = jnp.select(
            [converged, small, flat,
             lam > config.max_damping, it >= config.max_iterations],
            [GRADIENT_TOL, PARAMETER_TOL, FUNCTION_TOL, DAMPING_LIMIT, MAX_ITERATIONS],
            RUNNING)
        trace = jnp.where(jnp.arange(trace.shape[0]) >= it, cost, trace)
        return params, lin, accept, cost, lam, nu, it, jnp.int32(reason), trace

    state = jax.lax.while_loop(lambda s: s[7] == RUNNING, body, state)
    params, *_, cost, _, _, it, reason, trace = state
    return params, trace, it, cost0, cost, reason
