import dataclasses
from pathlib import Path

import pytest

from gr_jax.config import Config, ConfigError, load_config, to_dict
from gr_jax.config_tree import load, update
from gr_jax.losses.registry import LOSSES, PAPER_WEIGHTS
from gr_jax.models.pretrain import PretrainConfig

ROOT = Path(__file__).parent.parent
CONFIGS = sorted((ROOT / "experiments" / "configs").glob("*.yaml"))


def test_defaults_are_the_paper_values():
    c = Config()
    assert dict(c.losses.weights) == PAPER_WEIGHTS
    assert (c.refine.keyframe_queue_len, c.refine.frame_queue_len) == (11, 2)
    assert (c.refine.keyframe_translation, c.refine.frame_translation) == (0.05, 0.01)
    assert c.refine.keyframe_offsets == (-9, -6, -3, 1)


def test_the_pipeline_default_model_is_the_library_default():
    from gr_jax.models.depth_model import DEFAULT_MODEL

    assert Config().model == DEFAULT_MODEL


def test_paper_schedule_config_is_the_papers_and_the_defaults_are_tuned_apart():
    """The step counts and frozen group are tuned on val for gr_jax_base (6 / 2, none frozen);
    experiments/configs/paper_schedule.yaml restores the paper's 3 / 1 with the decoder frozen."""
    c = Config()
    assert (c.refine.keyframe_steps, c.refine.frame_steps, c.refine.freeze) == (6, 2, ())
    p = load_config(ROOT / "experiments" / "configs" / "paper_schedule.yaml")
    assert (p.refine.keyframe_steps, p.refine.frame_steps) == (3, 1)
    assert p.refine.freeze == ("decoder",) and dict(p.losses.weights) == PAPER_WEIGHTS


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_experiment_configs_load(path):
    cfg = load_config(path)
    assert cfg.losses.weights


def test_pretrain_recipe_loads_and_equals_the_defaults():
    cfg = load(PretrainConfig(), ROOT / "experiments" / "pretrain" / "gr_jax_small.yaml")
    assert dataclasses.replace(cfg, checkpoint_every=500) == PretrainConfig()
    assert isinstance(cfg.net.encoder_widths, tuple)


def test_round_trip_through_to_dict():
    cfg = load_config(overrides=["refine.freeze=[encoder, decoder]", "tsdf.frame_stride=2"])
    d = to_dict(cfg)
    assert d["refine"]["freeze"] == ["encoder", "decoder"]
    assert d["losses"]["weights"] == PAPER_WEIGHTS
    assert update(Config(), d) == cfg
    assert load_config(overrides=[]) == load_config(overrides=None) == Config()
    assert load_config(overrides="refine.lr=1e-4") == load_config(overrides=["refine.lr=1e-4"])


def test_overrides_apply_in_order_and_keep_types(tmp_path):
    cfg = load_config(overrides=["refine.lr=3e-4", "losses.consistency_reduce=mean",
                                 "refine.freeze=[]", "refine.lr=1e-4"])
    assert cfg.refine.lr == 1e-4 and cfg.losses.consistency_reduce == "mean"
    assert cfg.refine.freeze == ()
    f = tmp_path / "c.yaml"
    f.write_text("losses:\n  weights: {photometric: 1.0}\nrefine:\n  lr: 1e-5\n")
    cfg = load_config(f, ["refine.frame_steps=2"])  # file, then overrides
    assert dict(cfg.losses.weights) == {"photometric": 1.0}  # a file's weights replace
    assert cfg.refine.lr == 1e-5 and type(cfg.refine.lr) is float  # `1e-5`: a YAML string
    assert cfg.refine.frame_steps == 2
    assert to_dict(load_config(f))["losses"]["weights"] == {"photometric": 1.0}


@pytest.mark.parametrize("item, field, value", [
    ("refine.keyframe_steps=3", "keyframe_steps", 3),
    ("refine.keyframe_steps=3.0", "keyframe_steps", 3),  # integral float: taken as int
    ("refine.keyframe_steps=1e1", "keyframe_steps", 10),
    ("refine.lr=2", "lr", 2.0),
    ("refine.lr=1e-4", "lr", 1e-4),
    ("refine.lr=1.5E+2", "lr", 150.0),
    ("refine.per_frame=false", "per_frame", False),
    ("refine.keyframe_offsets=[-6, -3, 1]", "keyframe_offsets", (-6, -3, 1)),
    ("refine.keyframe_offsets=[-6, 2.0]", "keyframe_offsets", (-6, 2)),
    ("refine.freeze=encoder", "freeze", ("encoder",)),  # one scalar: a 1-tuple
])
def test_values_get_the_field_type(item, field, value):
    got = getattr(load_config(overrides=[item]).refine, field)
    assert got == value and type(got) is type(value)
    if isinstance(value, tuple):
        assert [type(v) for v in got] == [type(v) for v in value]


def test_strings_stay_strings():
    assert load_config(overrides=["model=123"]).model == "123"
    assert load_config(overrides=["model=a: b"]).model == "a: b"  # not YAML: the text itself
    assert load_config(overrides=["model='x y'"]).model == "x y"


def test_single_weight_override_merges():
    cfg = load_config(overrides=["losses.weights.consistency=0"])
    assert dict(cfg.losses.weights) == {**PAPER_WEIGHTS, "consistency": 0.0}
    cfg = load_config(overrides=["losses.weights={photometric: 1}"])
    assert cfg.losses.weights == (("photometric", 1.0),)


@pytest.mark.parametrize("item, needles", [
    ("refine.keyframe_steps=2.7", ["refine.keyframe_steps", "integer", "2.7"]),
    ("refine.keyframe_steps=true", ["refine.keyframe_steps", "integer", "True"]),
    ("refine.lr=abc", ["refine.lr", "number", "'abc'"]),
    ("refine.lr=[1,", ["refine.lr", "not valid YAML"]),
    ("refine.per_frame=1", ["refine.per_frame", "true or false", "1"]),
    ("refine.per_frame=yes please", ["refine.per_frame", "true or false"]),
    ("refine.keyframe_offsets=[-9, 1.5]", ["refine.keyframe_offsets[1]", "integer", "1.5"]),
    ("refine.keyframe_offsets={a: 1}", ["refine.keyframe_offsets", "list"]),
    ("model=", ["model", "string", "None"]),
    ("losses.foo=1", ["unknown key losses.foo", "alpha", "automask", "consistency_reduce",
                      "weights"]),
    ("refine.learning_rat=1", ["unknown key refine.learning_rat", "lr", "keyframe_steps"]),
    ("refin.lr=1", ["unknown key refin", "did you mean refine", "tsdf", "model"]),
    ("tsdf=1", ["tsdf is a section", "voxel_size", "frame_stride"]),
    ("refine=", ["refine is a section", "lr"]),
    ("refine.lr.x=1", ["refine.lr is a value", "not a section"]),
    ("losses.weights={sharpness: 1.0}", ["losses.weights", "unknown terms", "sharpness",
                                          *sorted(LOSSES)]),
    ("losses.weights.sharpness=1", ["losses.weights", "sharpness", *sorted(LOSSES)]),
    ("losses.weights={photometric: x}", ["losses.weights", "number", "'x'"]),
    ("losses.weights=3", ["losses.weights", "mapping"]),
    ("losses.consistency_reduce=max", ["losses.consistency_reduce", "'min', 'mean'"]),
    ("losses.weights={}", ["losses.weights", "no loss term"]),
    ("refine.lr=-1e-4", ["refine.lr=-0.0001", "> 0"]),
    ("tsdf.voxel_size=0", ["tsdf.voxel_size", "> 0"]),
    ("refine.keyframe_steps=-1", ["refine.keyframe_steps", ">= 0"]),
    ("refine.keyframe_offsets=[-3, 0]", ["refine.keyframe_offsets", "target itself"]),
    ("oracle.point_fraction=1.5", ["oracle.point_fraction", "(0, 1]"]),
    ("slam.n_features=10.5", ["slam.n_features", "integer"]),
    ("refine.lr", ["not KEY=VALUE"]),
    ("=1", ["not KEY=VALUE"]),
])
def test_bad_override_is_one_clear_error(item, needles):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=[item])
    msg = str(e.value)
    assert msg.startswith(f"--set {item}:") and "\n" not in msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert isinstance(e.value, ValueError)  # the CLI's one-line user errors


@pytest.mark.parametrize("text, needles", [
    ("refine:\n  keyframe_steps: 2.5\n", ["refine.keyframe_steps", "integer", "2.5"]),
    ("tsdf: 3\n", ["tsdf is a section", "voxel_size"]),
    ("losses:\n  weights: {shiny: 1}\n", ["unknown terms", "shiny", "photometric"]),
    ("refine:\n  bogus: 1\n", ["unknown key refine.bogus", "keyframe_steps"]),
    ("- 1\n- 2\n", ["expects a mapping"]),
    ("refine: [1\n", ["invalid YAML (line 2, column 1: expected"]),
])
def test_bad_file_names_the_file(tmp_path, text, needles):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ValueError) as e:
        load_config(f)
    msg = str(e.value)
    assert str(f) in msg and "\n" not in msg
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_missing_file_and_dataclass_checks(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(FileNotFoundError, match="not a file"):
        load_config(tmp_path)
    # __post_init__ errors of a nested section name the section
    with pytest.raises(ConfigError, match=r"--set net.height=97: net: height/width"):
        load(PretrainConfig(), None, ["net.height=97"])
    with pytest.raises(ConfigError, match=r"unknown key augment.hue.*brightness"):
        load(PretrainConfig(), None, ["augment.hue=0.1"])


def test_generic_over_new_sections_and_optional_fields():
    @dataclasses.dataclass(frozen=True)
    class Inner:
        capacity: int = 4
        name: str | None = None
        pair: tuple[int, float] = (1, 2.0)

    @dataclasses.dataclass(frozen=True)
    class Root:
        inner: Inner = Inner()
        on: bool = True

    cfg = load(Root(), None, ["inner.capacity=8", "inner.name=abc", "inner.pair=[2, 3]"])
    assert cfg == Root(Inner(8, "abc", (2, 3.0)))
    assert type(cfg.inner.pair[1]) is float
    assert load(cfg, None, ["inner.name=null"]).inner.name is None
    with pytest.raises(ConfigError, match=r"inner.pair expects a list of 2"):
        load(Root(), None, ["inner.pair=[1, 2, 3]"])
    with pytest.raises(ConfigError, match=r"unknown key inner.size.*capacity, name, pair"):
        load(Root(), None, ["inner.size=1"])


def test_union_section_takes_the_member_with_the_given_keys():
    from gr_jax.models.base_network import BaseNetConfig
    from gr_jax.models.network import DepthNetConfig

    recipes = Path(__file__).resolve().parents[1] / "experiments" / "pretrain"
    base = load(PretrainConfig(), recipes / "gr_jax_base.yaml")
    assert isinstance(base.net, BaseNetConfig) and base.net.height == 192
    small = load(PretrainConfig(), recipes / "gr_jax_small.yaml")
    assert isinstance(small.net, DepthNetConfig)
    with pytest.raises(ValueError, match="unknown key net.bogus"):
        load(PretrainConfig(), None, ["net.bogus=1"])
