from pathlib import Path

import pytest

from gr_jax.config import Config, load_config, to_dict
from gr_jax.losses.registry import PAPER_WEIGHTS

CONFIGS = sorted((Path(__file__).parent.parent / "experiments" / "configs").glob("*.yaml"))


def test_defaults_are_the_paper_values():
    c = Config()
    assert dict(c.losses.weights) == PAPER_WEIGHTS
    assert (c.refine.keyframe_queue_len, c.refine.frame_queue_len) == (11, 2)
    assert (c.refine.keyframe_translation, c.refine.frame_translation) == (0.05, 0.01)
    assert (c.refine.keyframe_steps, c.refine.frame_steps) == (3, 1)
    assert c.refine.keyframe_offsets == (-9, -6, -3, 1)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_experiment_configs_load(path):
    cfg = load_config(path)
    assert cfg.losses.weights


def test_overrides_and_round_trip(tmp_path):
    cfg = load_config(overrides=["refine.lr=3e-4", "losses.consistency_reduce=mean",
                                 "refine.freeze=[]"])
    assert cfg.refine.lr == 3e-4 and cfg.losses.consistency_reduce == "mean"
    assert cfg.refine.freeze == ()
    assert load_config(overrides=[]) == Config()
    f = tmp_path / "c.yaml"
    f.write_text("losses:\n  weights: {photometric: 1.0}\n")
    assert dict(load_config(f).losses.weights) == {"photometric": 1.0}
    assert to_dict(load_config(f))["losses"]["weights"] == {"photometric": 1.0}


def test_bad_config_raises(tmp_path):
    with pytest.raises(ValueError, match="unknown keys"):
        load_config(overrides=["refine.learning_rate=1"])
    with pytest.raises(ValueError, match="unknown terms"):
        load_config(overrides=["losses.weights={sharpness: 1.0}"])
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="expected key.path=value"):
        load_config(overrides=["refine.lr"])
