import jax
import numpy as np
import pytest
from model_helpers import TINY

from gr_jax.geometry.camera import Intrinsics
from gr_jax.models.depth_model import DepthModel, DepthNetwork, FlaxDepthNetwork


@pytest.fixture(scope="module")
def model():
    return DepthModel.create(TINY, seed=1)


def test_protocol_and_groups(model):
    assert isinstance(model, DepthNetwork)
    assert isinstance(model.network, DepthNetwork)
    assert model.input_size == (TINY.height, TINY.width)
    labels = model.param_groups()
    assert set(jax.tree.leaves(labels)) == {"encoder", "decoder"}
    p = model.init(jax.random.PRNGKey(1), (2, TINY.height, TINY.width, 3))
    assert jax.tree.structure(p) == jax.tree.structure(model.params)


@pytest.mark.parametrize("hw", [(16, 24), (45, 61)])
def test_predict_any_size(model, hw):
    x = np.random.default_rng(0).uniform(0, 1, (2, *hw, 3)).astype(np.float32)
    d = np.asarray(model.predict(x))
    assert d.shape == (2, *hw)
    assert np.isfinite(d).all() and d.min() >= TINY.min_depth * 0.999
    assert d.max() <= TINY.max_depth * 1.001
    np.testing.assert_array_equal(d, model.predict(x))


def test_predict_at_input_size_is_apply(model):
    x = np.random.default_rng(1).uniform(0, 1, (1, 16, 24, 3)).astype(np.float32)
    apply = jax.jit(model.apply)
    np.testing.assert_allclose(model.predict(x), apply(model.params, x), rtol=1e-5)


def test_to_input_rescales_intrinsics(model):
    intr = Intrinsics.create(100.0, 100.0, 47.5, 31.5, 96, 64)
    x, k = model.to_input(np.zeros((1, 64, 96, 3), np.float32), intr)
    assert x.shape == (1, 16, 24, 3)
    assert (k.width, k.height) == (24, 16)
    np.testing.assert_allclose([k.fx, k.cx, k.fy, k.cy], [25.0, 11.5, 25.0, 7.5], rtol=1e-6)


def test_save_load_round_trip(tmp_path, model):
    model.save(tmp_path / "m", note="hello")
    back = DepthModel.load(tmp_path / "m.msgpack")
    assert back.manifest["note"] == "hello"
    assert back.network.config == TINY
    for a, b in zip(jax.tree.leaves(back.params), jax.tree.leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)
    x = np.random.default_rng(2).uniform(0, 1, (1, 40, 40, 3)).astype(np.float32)
    np.testing.assert_array_equal(back.predict(x), model.predict(x))
    assert isinstance(DepthModel.load(tmp_path / "m.json").network, FlaxDepthNetwork)


def test_bad_input(model, tmp_path):
    with pytest.raises(ValueError, match="images"):
        model.predict(np.zeros((16, 24, 3), np.float32))
    with pytest.raises(ValueError, match="images"):
        model.predict(np.zeros((1, 16, 24, 4), np.float32))
    with pytest.raises(ValueError, match="images"):
        model.predict(np.zeros((1, 16, 24, 3), np.uint8))
    with pytest.raises(FileNotFoundError, match="no_such_model"):
        DepthModel.load("no_such_model")
    (tmp_path / "x.msgpack").write_bytes(b"")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(ValueError, match="x.json"):
        DepthModel.load(tmp_path / "x")
