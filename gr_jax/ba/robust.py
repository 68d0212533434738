"""Robust kernels as IRLS weights: rho(s) and rho'(s) of the whitened squared error s."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.ba.config import BAConfig


def rho(s: jax.Array, loss: str, delta: float) -> tuple[jax.Array, jax.Array]:
    """(rho(s), rho'(s)) for s >= 0; Huber and Cauchy with scale delta (Ceres / scipy form)."""
    d2 = delta * delta
    if loss == "squared":
        return s, jnp.ones_like(s)
    if loss == "huber":
        inlier = s <= d2
        root = jnp.sqrt(jnp.where(inlier, d2, s))
        return (jnp.where(inlier, s, 2.0 * delta * root - d2),
                jnp.where(inlier, 1.0, delta / root))
    if loss == "cauchy":
        return d2 * jnp.log1p(s / d2), 1.0 / (1.0 + s / d2)
    raise ValueError(f"loss: unknown robust loss {loss!r}")


def robust_cost(r: jax.Array, info: jax.Array, config: BAConfig) -> tuple[jax.Array, jax.Array]:
    """Residuals r [O, R] with information info [O, R] -> (cost [], IRLS weights [O, R]).

    cost = 0.5 * sum rho(s); the weights info * rho'(s) give the IRLS normal equations
    J^T W J and gradient J^T W r of that cost. Zero information means a masked residual.
    """
    e2 = info * r * r
    if config.robust_scope == "block":
        s = jnp.sum(e2, axis=-1)
        value, slope = rho(s, config.loss, config.loss_scale)
        return 0.5 * jnp.sum(value), info * slope[..., None]
    value, slope = rho(e2, config.loss, config.loss_scale)
    return 0.5 * jnp.sum(value), info * slope
