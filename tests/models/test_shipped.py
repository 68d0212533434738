"""The shipped gr_jax_small checkpoint (the tests' model; gr_jax_base, the default, has
test_shipped_base.py): it loads, its manifest is complete, and it still predicts depth."""

import json

import numpy as np
import pytest

from gr_jax.data.synthetic import list_sequences, load_sequence
from gr_jax.eval.depth_metrics import depth_metrics
from gr_jax.models.depth_model import SMALL_MODEL, DepthModel, resolve

# A regression guard, not a tuned number: the shipped model scores about 0.25 on this clip.
VAL_CLIP_ABS_REL_BOUND = 0.4


@pytest.fixture(scope="module")
def shipped():
    return DepthModel.load(SMALL_MODEL)


def test_shipped_files_and_manifest(shipped):
    weights, manifest_path = resolve(SMALL_MODEL)
    assert weights.stat().st_size <= 20 * 2**20
    manifest = json.loads(manifest_path.read_text())
    training = manifest["training"]
    assert training["data"]["split"] == "train" and training["steps"] > 0
    assert training["git_commit"] and training["wall_s"] > 0
    assert set(manifest["metrics"]["test"]) == set(list_sequences("test"))
    assert set(manifest["metrics"]["val"]) == set(list_sequences("val"))
    for m in manifest["metrics"]["test"].values():
        assert set(m["raw"]) >= {"abs_rel", "rmse", "delta1"}
    assert shipped.input_size == (shipped.network.config.height, shipped.network.config.width)


def test_shipped_predicts_finite_depth(shipped):
    x = np.random.default_rng(0).uniform(0, 1, (2, 120, 160, 3)).astype(np.float32)
    d = np.asarray(shipped.predict(x))
    assert d.shape == (2, 120, 160) and np.isfinite(d).all()
    c = shipped.network.config
    assert c.min_depth * 0.999 <= d.min() and d.max() <= c.max_depth * 1.001


@pytest.mark.slow
def test_shipped_abs_rel_on_rendered_val_clip(shipped):
    seq = load_sequence("val", list_sequences("val")[0], width=160, height=120, num_frames=12,
                        cache=False, progress=False)
    rgb = np.stack([seq[i].rgb for i in range(0, len(seq), 3)])
    gt = np.stack([seq[i].depth for i in range(0, len(seq), 3)])
    m = depth_metrics(np.asarray(shipped.predict(rgb)), gt)
    assert m["abs_rel"] < VAL_CLIP_ABS_REL_BOUND
