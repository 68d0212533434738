"""The shipped gr_jax_base: it loads by name, its manifest says what it is (data, steps, status,
how to resume), it predicts depth at any size, and refinement can freeze its groups."""

import json

import jax
import numpy as np
import optax
import pytest

from gr_jax.data.synthetic import list_sequences
from gr_jax.models.base_network import BaseNetConfig
from gr_jax.models.depth_model import DepthModel, resolve
from gr_jax.models.groups import freeze

NAME = "gr_jax_base"


@pytest.fixture(scope="module")
def base():
    return DepthModel.load(NAME)


def test_files_and_manifest(base):
    weights, manifest_path = resolve(NAME)
    assert weights.stat().st_size <= 8 * 2**20
    manifest = json.loads(manifest_path.read_text())
    training = manifest["training"]
    assert training["data"]["source"] in ("randomized", "mixed") and training["steps"] > 0
    assert len(training["data"]["sequences"]) >= 100 and training["wall_s"] > 0
    assert "--resume" in training["resume"] and training["status"]
    assert set(manifest["metrics"]["test"]) == set(list_sequences("test"))
    assert set(manifest["metrics"]["val"]) == set(list_sequences("val"))
    assert isinstance(base.network.config, BaseNetConfig)
    assert base.input_size[0] >= 192 and base.input_size[1] >= 256


def test_predicts_finite_depth_in_range(base):
    x = np.random.default_rng(0).uniform(0, 1, (1, 240, 320, 3)).astype(np.float32)
    d = np.asarray(base.predict(x))
    c = base.network.config
    assert d.shape == (1, 240, 320) and np.isfinite(d).all()
    assert c.min_depth * 0.999 <= d.min() and d.max() <= c.max_depth * 1.001


@pytest.mark.slow  # ~19 s; freezing is covered fast by test_base_network on a small config
def test_groups_freeze(base):
    labels = base.param_groups()
    opt = freeze(optax.adam(1e-3), base.params, "decoder", labels=labels)
    grads = jax.tree.map(np.ones_like, base.params)
    updates, _ = opt.update(grads, opt.init(base.params), base.params)
    assert all(not np.any(u) for u in jax.tree.leaves(updates["decoder"]))
    assert all(np.any(u) for u in jax.tree.leaves(updates["encoder"]))
