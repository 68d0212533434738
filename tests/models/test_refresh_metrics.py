"""experiments/pretrain/refresh_metrics.py: a manifest gains the metrics of sequences a split
gained, at the stride of its other entries, and nothing else changes."""

import importlib.util
import json
from pathlib import Path

import jax
import pytest
from model_helpers import TINY_NET, FakeSource

from gr_jax.models.depth_model import DepthModel

_PATH = Path(__file__).resolve().parents[2] / "experiments" / "pretrain" / "refresh_metrics.py"
_spec = importlib.util.spec_from_file_location("refresh_metrics", _PATH)
rm = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rm)


def test_missing_sequences_are_added_at_the_split_stride(tmp_path, monkeypatch):
    src = FakeSource()
    monkeypatch.setattr(rm.synthetic, "list_sequences", src.list_sequences)
    monkeypatch.setattr(rm.synthetic, "load_sequence", src.load_sequence)
    model = DepthModel(TINY_NET, TINY_NET.init(jax.random.PRNGKey(0)))
    old = {"frames": 2, "stride": 3, "raw": {"abs_rel": 9.0}, "median_scaled": {"abs_rel": 9.0}}
    model.save(tmp_path / "m", metrics={"val": {}, "test": {"t0": old}})
    path = tmp_path / "m.json"
    weights = (tmp_path / "m.msgpack").read_bytes()
    added = rm.refresh(path, ["val", "test"], everything=False)
    assert added == {"val": ["v"], "test": ["t1"]}
    m = json.loads(path.read_text())
    assert m["metrics"]["test"]["t0"] == old  # kept, not re-evaluated
    assert m["metrics"]["test"]["t1"]["stride"] == 3  # the stride test was taken at
    assert m["metrics"]["test"]["t1"]["frames"] == 2  # FakeSource: 6 frames, every 3rd
    assert m["metrics"]["val"]["v"]["stride"] == 5  # no entry yet, no run config: 5
    assert 0 < m["metrics"]["val"]["v"]["raw"]["abs_rel"] < 9
    assert m["metrics_added"][-1]["sequences"] == added
    assert (tmp_path / "m.msgpack").read_bytes() == weights  # the weights are not written
    assert rm.refresh(path, ["val", "test"], everything=False) == {}  # nothing left to add
    assert len(json.loads(path.read_text())["metrics_added"]) == 1


def test_mixed_strides_are_refused():
    manifest = {"metrics": {"val": {"a": {"stride": 5}, "b": {"stride": 10}}}}
    with pytest.raises(ValueError, match="several strides"):
        rm.split_stride(manifest, "val")
