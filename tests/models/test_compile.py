"""conv_jit: the depth networks' jits with XLA's own CPU convolutions compute the same function
as the backend's defaults (value and gradient), and the opt-out keeps the defaults."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.models import compile as cc
from gr_jax.models.base_network import BaseNetConfig
from gr_jax.models.depth_model import FlaxDepthNetwork


@pytest.fixture
def fresh_options(monkeypatch):
    cc.conv_compiler_options.cache_clear()
    yield monkeypatch
    cc.conv_compiler_options.cache_clear()


def test_options_on_cpu(fresh_options):
    opts = cc.conv_compiler_options()
    if jax.default_backend() == "cpu":
        # either the option (this XLA knows it) or nothing (it does not): never anything else
        assert opts in ({}, cc.CPU_CONV_OPTIONS)
    else:
        assert opts == {}


def test_opt_out_keeps_defaults(fresh_options):
    fresh_options.setenv(cc.ENV_KEEP_DEFAULTS, "1")
    assert cc.conv_compiler_options() == {}


def test_same_function_as_defaults():
    cfg = BaseNetConfig(height=64, width=64, stage_widths=(8, 16, 16, 16),
                        decoder_widths=(8, 8, 16, 16), guide_width=8, stem_width=8)
    net = FlaxDepthNetwork(cfg)
    params = net.init(jax.random.PRNGKey(0))
    images = jnp.asarray(np.random.default_rng(0).random((2, 64, 64, 3), np.float32))

    def loss(p):
        return jnp.mean(jnp.log(net.apply(p, images)) ** 2)

    v0, g0 = jax.jit(jax.value_and_grad(loss))(params)
    v1, g1 = cc.conv_jit(jax.value_and_grad(loss))(params)
    # float32 sums in a different order: relative error of a few ulps per accumulation
    np.testing.assert_allclose(float(v1), float(v0), rtol=1e-5)
    for a, b in zip(jax.tree.leaves(g1), jax.tree.leaves(g0), strict=True):
        scale = float(jnp.max(jnp.abs(b))) + 1e-12
        assert float(jnp.max(jnp.abs(a - b))) <= 1e-4 * scale
    d0 = jax.jit(net.apply)(params, images)
    d1 = cc.conv_jit(net.apply)(params, images)
    np.testing.assert_allclose(np.asarray(d1), np.asarray(d0), rtol=1e-5)
