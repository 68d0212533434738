"""experiments/pretrain/fit_check.py: which randomised rooms a model's manifest says it saw."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

_PATH = Path(__file__).resolve().parents[2] / "experiments" / "pretrain" / "fit_check.py"
_spec = importlib.util.spec_from_file_location("fit_check", _PATH)
fc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fc)


def _model(cfg: dict | None):
    return SimpleNamespace(manifest={} if cfg is None else {"training": {"pretrain_config": cfg}})


def test_trained_rooms_follow_the_manifest():
    mixed = _model({"train_data": "mixed", "train_first": 1600, "train_sequences": 1600})
    rooms = fc.training_setup(mixed)["rooms"]
    assert rooms == range(1600, 3200)
    assert 0 not in rooms and 3199 in rooms
    # the split rooms alone, or no training record: no randomised room was seen
    split_only = _model({"train_data": "synthetic", "train_sequences": 0})
    assert len(fc.training_setup(split_only)["rooms"]) == 0
    assert len(fc.training_setup(_model(None))["rooms"]) == 0


def test_the_shipped_base_model_saw_the_first_rooms_and_small_none():
    from gr_jax.models.depth_model import DepthModel

    base = fc.training_setup(DepthModel.load("gr_jax_base"))["rooms"]
    assert 0 in base and 6000 not in base
    assert len(fc.training_setup(DepthModel.load("gr_jax_small"))["rooms"]) == 0


def test_split_rooms_are_read_as_each_model_trained_on_them():
    from gr_jax.models.depth_model import DepthModel

    base = fc.training_setup(DepthModel.load("gr_jax_base"))
    assert (base["source"], base["split_frames"], base["split_trained"]) == ("mixed", 240, True)
    small = fc.training_setup(DepthModel.load("gr_jax_small"))
    assert (small["split_frames"], small["split_trained"]) == (80, True)
    only = fc.training_setup(_model({"train_data": "randomized", "train_sequences": 160}))
    assert only["split_trained"] is False and only["rooms"] == range(0, 160)
