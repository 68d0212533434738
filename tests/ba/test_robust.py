"""Robust kernels: scipy's definitions, rho' is the derivative of rho, IRLS weights."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.ba.config import BAConfig
from gr_jax.ba.robust import rho, robust_cost


@pytest.mark.parametrize("loss", ["huber", "cauchy", "squared"])
def test_rho_definition_and_derivative(loss):
    with jax.enable_x64(True):
        s = jnp.linspace(0.0, 30.0, 301)
        d = 2.0
        value, slope = rho(s, loss, d)
        z = np.asarray(s) / d**2  # scipy: f_scale^2 * rho(f^2 / f_scale^2)
        scipy_rho = {"huber": np.where(z <= 1, z, 2 * np.sqrt(z) - 1), "cauchy": np.log1p(z),
                     "squared": z}[loss]
        np.testing.assert_allclose(value, d**2 * scipy_rho, rtol=1e-12)
        grad = jax.vmap(jax.grad(lambda x: rho(x, loss, d)[0]))(s)
        np.testing.assert_allclose(slope, grad, rtol=1e-12)


def test_block_and_component_scopes():
    r = jnp.array([[3.0, 4.0], [0.1, 0.2]])
    info = jnp.ones_like(r)
    cfg = BAConfig(loss_scale=2.0)
    cost, w = robust_cost(r, info, cfg)
    # block: s = 25 -> 2*2*5 - 4 = 16; s = 0.05 -> 0.05
    np.testing.assert_allclose(cost, 0.5 * (16.0 + 0.05), rtol=1e-6)
    np.testing.assert_allclose(w[0], [0.4, 0.4], rtol=1e-6)
    cost_c, w_c = robust_cost(r, info, BAConfig(loss_scale=2.0, robust_scope="component"))
    np.testing.assert_allclose(cost_c, 0.5 * (8.0 + 12.0 + 0.05), rtol=1e-6)
    np.testing.assert_allclose(w_c[0], [2 / 3, 0.5], rtol=1e-6)
    masked = robust_cost(r, jnp.zeros_like(r), cfg)
    assert float(masked[0]) == 0.0 and np.all(np.asarray(masked[1]) == 0)


def test_config_rejects_unknown_names():
    with pytest.raises(ValueError, match="loss"):
        BAConfig(loss="tukey")
    with pytest.raises(ValueError, match="robust_scope"):
        BAConfig(robust_scope="pair")
