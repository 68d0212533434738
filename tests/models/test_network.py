import jax
import jax.numpy as jnp
import numpy as np
import pytest
from model_helpers import TINY, TINY_NET, images

from gr_jax.models.network import DepthNetConfig, depth_to_sigmoid_logit, disp_to_depth

APPLY = jax.jit(TINY_NET.apply)


def test_shapes_range_and_groups(tiny_params):
    params = tiny_params
    assert set(params) == {"encoder", "decoder"}
    x = images(3)
    d = APPLY(params, x)
    assert d.shape == (3, TINY.height, TINY.width)
    assert bool(jnp.all(jnp.isfinite(d)))
    assert float(d.min()) >= TINY.min_depth and float(d.max()) <= TINY.max_depth


def test_untrained_output_near_init_depth(tiny_params):
    d = APPLY(tiny_params, jnp.full((1, TINY.height, TINY.width, 3), 0.5))
    assert 0.5 * TINY.init_depth < float(jnp.median(d)) < 2.0 * TINY.init_depth


def test_deterministic():
    p1, p2, p3 = (TINY_NET.init(jax.random.PRNGKey(s)) for s in (3, 3, 4))
    leaves = lambda p: jax.tree.leaves(p)
    assert all(np.array_equal(a, b) for a, b in zip(leaves(p1), leaves(p2), strict=True))
    assert not any(np.array_equal(a, b) for a, b in zip(leaves(p1), leaves(p3), strict=True)
                   if np.std(a) > 0)
    x = images(2)
    assert np.array_equal(APPLY(p1, x), APPLY(p2, x))


def test_disp_to_depth_endpoints_and_logit_inverse():
    d = disp_to_depth(jnp.array([0.0, 1.0]), 0.1, 10.0)
    np.testing.assert_allclose(d, [10.0, 0.1], rtol=1e-6)
    s = jax.nn.sigmoid(depth_to_sigmoid_logit(2.5, 0.1, 10.0))
    np.testing.assert_allclose(disp_to_depth(s, 0.1, 10.0), 2.5, rtol=1e-5)


@pytest.mark.parametrize("kw", [dict(height=36), dict(decoder_widths=(8, 8)),
                                dict(min_depth=3.0)])
def test_config_rejects_bad_values(kw):
    with pytest.raises(ValueError):
        DepthNetConfig(**kw)


def test_config_dict_round_trip():
    import dataclasses
    d = dataclasses.asdict(TINY)
    d["encoder_widths"] = list(d["encoder_widths"])
    assert DepthNetConfig.from_dict(d) == TINY
    with pytest.raises(ValueError, match="unknown"):
        DepthNetConfig.from_dict({"bogus": 1})
