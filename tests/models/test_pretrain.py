import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from model_helpers import TINY

from gr_jax.models.depth_model import DepthModel
from gr_jax.models.pretrain import PretrainConfig, batch_indices, pretrain

CFG = PretrainConfig(net=TINY, steps=4, batch_size=4, warmup_steps=1, train_frames=6,
                     val_stride=2, test_stride=3, checkpoint_every=2, lr=1e-2)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory, fake_source_module):
    out = tmp_path_factory.mktemp("full")
    model = pretrain(out, CFG, source=fake_source_module, name="tiny", progress=False)
    return out, model


@pytest.fixture(scope="module")
def fake_source_module():
    from model_helpers import FakeSource
    return FakeSource()


def test_batch_indices_cover_each_epoch_once():
    n, b = 10, 3
    per_epoch = [np.concatenate([batch_indices(n, b, s, 7) for s in range(e * 3, e * 3 + 3)])
                 for e in range(2)]
    for idx in per_epoch:
        assert len(set(idx.tolist())) == 9
    assert not np.array_equal(per_epoch[0], per_epoch[1])
    np.testing.assert_array_equal(batch_indices(n, b, 4, 7), batch_indices(n, b, 4, 7))


def test_full_run_writes_model_manifest_history(full_run):
    out, model = full_run
    manifest = json.loads((out / "tiny.json").read_text())
    assert manifest["training"]["steps"] == 4
    assert manifest["training"]["data"]["frames"] == 12
    assert set(manifest["metrics"]["test"]) == {"t0", "t1"}
    m = manifest["metrics"]["val"]["v"]
    assert set(m) == {"frames", "stride", "raw", "median_scaled"}
    assert 0 < m["raw"]["abs_rel"] < 10 and m["frames"] == 3
    rows = [json.loads(r) for r in (out / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [3, 4]
    loaded = DepthModel.load(out / "tiny")
    for a, b in zip(jax.tree.leaves(loaded.params), jax.tree.leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)


def test_resume_matches_uninterrupted(full_run, tmp_path, fake_source_module):
    out_full, model = full_run
    assert pretrain(tmp_path, CFG, stop_at=2, source=fake_source_module,
                    progress=False) is None
    assert json.loads((tmp_path / "progress.json").read_text())["step"] == 2
    with pytest.raises(ValueError, match="resume"):
        pretrain(tmp_path, CFG, source=fake_source_module, progress=False)
    resumed = pretrain(tmp_path, resume=True, source=fake_source_module, name="tiny",
                       evaluate_test=False, progress=False)
    for a, b in zip(jax.tree.leaves(resumed.params), jax.tree.leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_setup(tmp_path, fake_source_module):
    with pytest.raises(FileNotFoundError, match="progress.json"):
        pretrain(tmp_path, resume=True, source=fake_source_module)
    big = dataclasses.replace(CFG, batch_size=64)
    with pytest.raises(ValueError, match="batch size"):
        pretrain(tmp_path / "b", big, source=fake_source_module, progress=False)


def test_resume_of_finished_run_reexports(full_run, tmp_path, fake_source_module):
    import shutil
    out_full, model = full_run
    shutil.copytree(out_full, tmp_path / "run")
    again = pretrain(tmp_path / "run", resume=True, source=fake_source_module, name="again",
                     evaluate_test=False, progress=False)
    for a, b in zip(jax.tree.leaves(again.params), jax.tree.leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)
    manifest = json.loads((tmp_path / "run" / "again.json").read_text())
    assert manifest["training"]["steps"] == 4 and manifest["training"]["data"]["frames"] == 12
    assert manifest["metrics"]["test"] == {}


def test_init_from_starts_at_the_given_weights(full_run, tmp_path, fake_source_module):
    """A fine-tuning run starts from init_from's weights: after zero steps (stop_at=0 exports
    nothing, so run one step at lr 0) the weights are the start model's."""
    out_full, model = full_run
    cfg = dataclasses.replace(CFG, init_from=str(out_full / "tiny"), steps=1, lr=0.0,
                              warmup_steps=0)
    tuned = pretrain(tmp_path, cfg, source=fake_source_module, name="ft",
                     evaluate_test=False, progress=False)
    for a, b in zip(jax.tree.leaves(tuned.params), jax.tree.leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)
    other = dataclasses.replace(cfg, net=dataclasses.replace(TINY, encoder_widths=(8, 8, 16)))
    with pytest.raises(ValueError, match="init_from"):
        pretrain(tmp_path / "bad", other, source=fake_source_module, progress=False)


def test_mixed_source_lists_randomised_and_split_rooms():
    from gr_jax.data.synthetic.randomize import MixedSource, room_names
    from gr_jax.data.synthetic.splits import list_sequences
    src = MixedSource(3, 4, split_frames=5)
    assert src.list_sequences("train") == room_names(3) + list_sequences("train")
    assert src.list_sequences("val") == list_sequences("val")
    with pytest.raises(ValueError, match="split_frames"):
        MixedSource(3, 4, split_frames=0)
    # a later stage's rooms: indices 10-12, none of the first three
    later = MixedSource(3, 4, split_frames=5, first=10)
    assert later.list_sequences("train")[:3] == ["dr_0010", "dr_0011", "dr_0012"]
    assert not set(later.list_sequences("train")[:3]) & set(room_names(3))
    with pytest.raises(ValueError, match="first"):
        MixedSource(3, 4, first=-1)


def test_train_first_selects_the_source_rooms_and_is_fixed_on_resume():
    from gr_jax.models.pretrain import PretrainConfig, _default_source, with_overrides
    cfg = PretrainConfig.from_dict({"train_data": "mixed", "train_sequences": 2,
                                    "train_first": 5})
    assert _default_source(cfg).list_sequences("train")[:2] == ["dr_0005", "dr_0006"]
    with pytest.raises(ValueError, match="train_first"):
        with_overrides(cfg, {"train_first": 0}, resume=True)
    with pytest.raises(ValueError, match="train_first"):
        PretrainConfig.from_dict({"train_first": -1})


def test_ema_update_warms_up_then_holds_the_decay():
    from gr_jax.models.pretrain import ema_update
    e, p = {"w": np.zeros(3, np.float32)}, {"w": np.ones(3, np.float32)}
    # n = 0: d = min(0.99, 1 / 10) = 0.1, so the average moves 90 % of the way
    np.testing.assert_allclose(ema_update(e, p, 0, 0.99)["w"], 0.9, rtol=1e-6)
    # late in a run the decay itself: 1 - 0.99
    np.testing.assert_allclose(ema_update(e, p, 100000, 0.99)["w"], 0.01, rtol=1e-4)


def test_ema_run_exports_the_average_and_resumes_exactly(tmp_path, fake_source_module):
    import flax.serialization

    from gr_jax.models import checkpoint
    cfg = dataclasses.replace(CFG, ema_decay=0.5, val_every=2)
    model = pretrain(tmp_path / "a", cfg, source=fake_source_module, name="m",
                     evaluate_test=False, progress=False)
    averaged = checkpoint.load(tmp_path / "a" / "ema_params.msgpack",
                               {"params": model.params, "start": 0, "step": 0})["params"]
    live = flax.serialization.from_state_dict(
        model.params, checkpoint.load(tmp_path / "a" / "state.msgpack")["params"])
    for a, b in zip(jax.tree.leaves(model.params), jax.tree.leaves(averaged), strict=True):
        np.testing.assert_array_equal(a, b)
    moved = [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(model.params),
                                                      jax.tree.leaves(live), strict=True)]
    assert any(moved), "the exported weights are the live ones, not their average"
    rows = [json.loads(r) for r in (tmp_path / "a" / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [2, 4]
    assert all(np.isfinite(r["live_val_abs_rel"]) for r in rows)
    assert pretrain(tmp_path / "b", cfg, stop_at=2, source=fake_source_module,
                    progress=False) is None
    resumed = pretrain(tmp_path / "b", resume=True, source=fake_source_module, name="m",
                       evaluate_test=False, progress=False)
    for a, b in zip(jax.tree.leaves(resumed.params), jax.tree.leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)


def test_ema_decay_out_of_range_is_refused():
    with pytest.raises(ValueError, match="ema_decay"):
        PretrainConfig.from_dict({"ema_decay": 1.0})


def _leaves(tree):
    return jax.tree.leaves(tree)


def test_ema_added_on_resume_starts_at_the_current_weights(tmp_path, fake_source_module):
    from gr_jax.models import checkpoint
    assert pretrain(tmp_path, CFG, stop_at=2, source=fake_source_module,
                    progress=False) is None
    assert not (tmp_path / "ema_params.msgpack").exists()
    w2 = checkpoint.load(tmp_path / "state.msgpack")["params"]
    with pytest.raises(ValueError, match="keeps .*batch_size"):
        pretrain(tmp_path, resume=True, overrides={"batch_size": 2},
                 source=fake_source_module, progress=False)
    # one step: n = 0 of the average, d = min(0.5, 1 / 10) = 0.1
    assert pretrain(tmp_path, resume=True, stop_at=3, overrides={
        "ema_decay": 0.5, "augment": {"grayscale": 0.5}}, source=fake_source_module,
        progress=False) is None
    w3 = checkpoint.load(tmp_path / "state.msgpack")["params"]
    saved = checkpoint.load(tmp_path / "ema_params.msgpack")
    assert int(saved["step"]) == 3 and int(saved["start"]) == 2
    for a, b2, b3 in zip(_leaves(saved["params"]), _leaves(w2), _leaves(w3), strict=True):
        np.testing.assert_allclose(a, 0.1 * b2 + 0.9 * b3, rtol=1e-5, atol=1e-7)
    config = json.loads((tmp_path / "progress.json").read_text())["config"]
    assert config["augment"]["grayscale"] == 0.5 and config["augment"]["flip_prob"] == 0.5
    # resumed again (its saved config now has the average): the same as going on at once
    again = pretrain(tmp_path, resume=True, source=fake_source_module, name="m",
                     evaluate_test=False, progress=False)
    ref = tmp_path / "ref"
    pretrain(ref, CFG, stop_at=2, source=fake_source_module, progress=False)
    once = pretrain(ref, resume=True, overrides={"ema_decay": 0.5, "augment": {
        "grayscale": 0.5}}, source=fake_source_module, name="m", evaluate_test=False,
        progress=False)
    for a, b in zip(_leaves(again.params), _leaves(once.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)


def test_a_stale_average_restarts_at_the_current_weights(tmp_path, fake_source_module):
    from gr_jax.models import checkpoint
    from gr_jax.models.pretrain import load_average
    cfg = dataclasses.replace(CFG, ema_decay=0.5)
    assert pretrain(tmp_path, cfg, stop_at=2, source=fake_source_module,
                    progress=False) is None
    params = checkpoint.load(tmp_path / "state.msgpack")["params"]
    avg, start = load_average(tmp_path, params, 2)
    assert start == 0 and any(not np.array_equal(a, b) for a, b in
                              zip(_leaves(avg), _leaves(params), strict=True))
    avg, start = load_average(tmp_path, params, 3)  # the file is from step 2: stale
    assert start == 3 and all(np.array_equal(a, b) for a, b in
                              zip(_leaves(avg), _leaves(params), strict=True))
    checkpoint.save(tmp_path / "ema_params.msgpack", params)  # bare weights, as written before
    assert load_average(tmp_path, params, 5)[1] == 0


def test_a_finished_run_reexports_with_an_average_added(full_run, tmp_path, fake_source_module):
    import shutil
    out_full, model = full_run
    shutil.copytree(out_full, tmp_path / "run")
    again = pretrain(tmp_path / "run", resume=True, overrides={"ema_decay": 0.9},
                     source=fake_source_module, name="again", evaluate_test=False,
                     progress=False)
    for a, b in zip(_leaves(again.params), _leaves(model.params), strict=True):
        np.testing.assert_array_equal(a, b)


def test_overrides_take_the_settings_types_and_ranges():
    from gr_jax.models.pretrain import with_overrides
    cfg = with_overrides(CFG, {"lr": "2e-4", "steps": 10.0, "augment": {"noise": "1e-2"}})
    assert cfg.lr == 2e-4 and cfg.steps == 10 and isinstance(cfg.steps, int)
    assert cfg.augment.noise == 0.01
    with pytest.raises(ValueError, match="lr: expected a number"):
        with_overrides(CFG, {"lr": "fast"})
    with pytest.raises(ValueError, match="augment.grayscale"):
        with_overrides(CFG, {"augment": {"grayscale": 1.5}})


def test_best_of_live_weights_is_not_compared_with_averaged_scores(tmp_path):
    from gr_jax.models.pretrain import BEST_INFO, _saved_best
    judge = {"averaged": False, "val_stride": 5, "val": ["v"]}
    (tmp_path / BEST_INFO).write_text(json.dumps(
        {"step": 4, "score": 0.1, "file": "best_params_4.msgpack", **judge}))
    assert _saved_best(tmp_path, 6, judge)["step"] == 4
    fresh = _saved_best(tmp_path, 6, {**judge, "averaged": True})
    assert fresh["step"] is None and fresh["file"] is None  # its file is not the new best's
    assert _saved_best(tmp_path, 3, judge)["step"] is None
    # scored on other val sequences: not comparable, not even for export
    other = {**judge, "val": ["v", "w"]}
    assert _saved_best(tmp_path, 6, other)["step"] is None
    assert _saved_best(tmp_path, 6, other, legacy_ok=True)["step"] is None
    # saved before the val sequences were recorded: not compared in training, but exported
    (tmp_path / BEST_INFO).write_text(json.dumps(
        {"step": 4, "score": 0.1, "file": "best_params_4.msgpack", "averaged": False,
         "val_stride": 5}))
    assert _saved_best(tmp_path, 6, judge)["step"] is None
    assert _saved_best(tmp_path, 6, judge, legacy_ok=True)["step"] == 4


def test_validation_weighs_each_val_sequence_the_same():
    from gr_jax.models.pretrain import validate_split
    net = PretrainConfig().net
    gt = np.full((1, 4, 4), 2.0, np.float32)
    frames = {"short": (np.zeros((1, 4, 4, 3), np.uint8), gt),  # predicted 1.0: AbsRel 0.5
              "long": (np.ones((9, 4, 4, 3), np.uint8), np.repeat(gt, 9, axis=0))}  # exact

    def apply(params, x):  # depth 1 on the all-zero frames, 2 on the others
        return jnp.where(jnp.max(x, axis=(1, 2, 3)) > 0, 2.0, 1.0)[:, None, None] + 0 * x[..., 0]

    m = validate_split(apply, None, frames, net)
    np.testing.assert_allclose(m["sequences"]["short"][0], 0.5, rtol=1e-6)
    np.testing.assert_allclose(m["sequences"]["long"][0], 0.0, atol=1e-6)
    np.testing.assert_allclose(m["abs_rel"], 0.25, rtol=1e-6)  # pooled frames would give 0.05
    np.testing.assert_allclose(m["abs_rel_median"], 0.0, atol=1e-6)


def test_load_frames_holds_every_stride_th_frame_of_each_sequence_in_order():
    """Sequences are loaded one by one into memory maps of their own and copied out (peak
    memory the data once): the result is every stride-th frame of each named sequence, in
    order, rgb as rounded uint8."""
    from model_helpers import FakeSource

    from gr_jax.models.pretrain import load_frames

    src = FakeSource()
    rgb, depth = load_frames(src, "train", ["a", "b"], 40, 48, 5, stride=2)
    want = [src.load_sequence("train", n, 48, 40, 5) for n in ("a", "b")]
    frames = [s[i] for s in want for i in (0, 2, 4)]
    assert rgb.shape == (6, 40, 48, 3) and rgb.dtype == np.uint8
    assert depth.shape == (6, 40, 48) and depth.dtype == np.float32
    np.testing.assert_array_equal(depth, np.stack([f.depth for f in frames]))
    np.testing.assert_array_equal(
        rgb, np.clip(np.rint(np.stack([f.rgb for f in frames]) * 255.0), 0, 255).astype(np.uint8))
