"""gr_jax_base's network: shapes and range, parameter groups and freezing, convex upsampling,
config checks, save/load round trip, and a tiny training run that lowers the loss."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from gr_jax.models import checkpoint
from gr_jax.models.base_network import (
    BaseNetConfig,
    convex_upsample,
    depth_to_logit,
    neighbours3x3,
    space_to_depth,
    u_to_depth,
)
from gr_jax.models.depth_model import DepthModel, FlaxDepthNetwork, net_config_from_dict
from gr_jax.models.groups import freeze
from gr_jax.models.pretrain import PretrainConfig, pretrain

TINY_BASE = BaseNetConfig(height=32, width=64, stem_width=8, stage_widths=(8, 8, 16, 16),
                          stage_blocks=(1, 1, 1, 1), decoder_widths=(8, 8, 8, 16),
                          guide_width=8, norm_groups=4)
NET = FlaxDepthNetwork(TINY_BASE)


@pytest.fixture(scope="module")
def params():
    return NET.init(jax.random.PRNGKey(0))


def _images(n, seed=0):
    return np.random.default_rng(seed).uniform(0, 1, (n, 32, 64, 3)).astype(np.float32)


def test_shapes_range_and_groups(params):
    d = np.asarray(jax.jit(NET.apply)(params, _images(3)))
    assert d.shape == (3, 32, 64)
    assert np.all(np.isfinite(d)) and d.min() >= 0.1 and d.max() <= 20.0
    assert set(params) == {"encoder", "decoder"}
    labels = NET.param_groups(params)
    assert set(jax.tree.leaves(labels["encoder"])) == {"encoder"}
    assert set(jax.tree.leaves(labels["decoder"])) == {"decoder"}
    # the stem and the upsampling mask branch are where refinement expects them
    assert "stem" in params["encoder"] and "guide1" in params["decoder"]


@pytest.mark.slow  # ~13 s, mostly compiling the convex-upsampling head
def test_untrained_output_near_init_depth():
    cfg = dataclasses.replace(TINY_BASE, init_depth=3.0)
    net = FlaxDepthNetwork(cfg)
    p = net.init(jax.random.PRNGKey(1))
    p["decoder"]["head"]["kernel"] = jnp.zeros_like(p["decoder"]["head"]["kernel"])
    np.testing.assert_allclose(np.asarray(net.apply(p, _images(1))), 3.0, rtol=1e-4)


@pytest.mark.parametrize("frozen,trained", [("decoder", "encoder"), ("encoder", "decoder")])
def test_freeze_keeps_group_bit_identical(params, frozen, trained):
    x = _images(2, 1)
    grad = jax.grad(lambda p: jnp.mean(jnp.log(NET.apply(p, x)) ** 2))
    opt = freeze(optax.adamw(1e-2, weight_decay=0.1), params, frozen,
                 labels=NET.param_groups(params))

    @jax.jit
    def step(p, s):
        u, s = opt.update(grad(p), s, p)
        return optax.apply_updates(p, u), s

    p, s = step(params, opt.init(params))
    for a, b in zip(jax.tree.leaves(p[frozen]), jax.tree.leaves(params[frozen]), strict=True):
        np.testing.assert_array_equal(a, b)
    moved = [not np.array_equal(a, b) for a, b in
             zip(jax.tree.leaves(p[trained]), jax.tree.leaves(params[trained]), strict=True)]
    assert all(moved)


def test_convex_upsample_limits():
    x = jnp.asarray(np.random.default_rng(0).uniform(0, 1, (1, 3, 4, 2)), jnp.float32)
    # all weight on the centre neighbour: nearest-neighbour upsampling
    centre = np.full((1, 3, 4, 9, 2, 2), -30.0, np.float32)
    centre[:, :, :, 4] = 30.0
    up = convex_upsample(x, jnp.asarray(centre.reshape(1, 3, 4, 36)), 2)
    np.testing.assert_allclose(up, jnp.repeat(jnp.repeat(x, 2, 1), 2, 2), atol=1e-6)
    # equal weights: the 3x3 (edge-replicated) mean, and always inside the neighbours' range
    up = convex_upsample(x, jnp.zeros((1, 3, 4, 36)), 2)
    mean = neighbours3x3(x).mean(axis=3)
    np.testing.assert_allclose(up[:, ::2, ::2], mean, rtol=1e-5)
    rnd = jnp.asarray(np.random.default_rng(1).normal(0, 3, (1, 3, 4, 36)), jnp.float32)
    up = convex_upsample(x, rnd, 2)
    nb = neighbours3x3(x)
    lo = jnp.repeat(jnp.repeat(nb.min(3), 2, 1), 2, 2)
    hi = jnp.repeat(jnp.repeat(nb.max(3), 2, 1), 2, 2)
    assert bool(jnp.all(up >= lo - 1e-6)) and bool(jnp.all(up <= hi + 1e-6))


def test_space_to_depth_and_depth_mapping():
    x = jnp.arange(2 * 4 * 4 * 3, dtype=jnp.float32).reshape(2, 4, 4, 3)
    s = space_to_depth(x, 2)
    assert s.shape == (2, 2, 2, 12)
    np.testing.assert_array_equal(s[1, 1, 0].reshape(2, 2, 3), x[1, 2:4, 0:2])
    np.testing.assert_allclose(u_to_depth(jnp.array([0.0, 1.0]), 0.1, 20.0), [0.1, 20.0],
                               rtol=1e-6)
    u = jax.nn.sigmoid(depth_to_logit(2.5, 0.1, 20.0))
    np.testing.assert_allclose(u_to_depth(u, 0.1, 20.0), 2.5, rtol=1e-5)


@pytest.mark.parametrize("kw", [dict(height=40), dict(stage_blocks=(1, 0, 1, 1)),
                                dict(decoder_widths=(8, 8, 8)), dict(arch="unet"),
                                dict(init_depth=30.0)])
def test_config_rejects_bad_values(kw):
    with pytest.raises(ValueError):
        dataclasses.replace(TINY_BASE, **kw)


def test_config_dispatch_and_round_trip():
    d = json.loads(json.dumps(dataclasses.asdict(TINY_BASE)))
    assert net_config_from_dict(d) == TINY_BASE
    assert type(net_config_from_dict({"height": 64, "width": 64})).__name__ == "DepthNetConfig"
    with pytest.raises(ValueError, match="unknown"):
        net_config_from_dict({**d, "widths": [1]})


def test_save_load_round_trip(tmp_path, params):
    model = DepthModel(NET, params)
    model.save(tmp_path / "base", name="base")
    loaded = DepthModel.load(tmp_path / "base")
    assert loaded.network.config == TINY_BASE
    for a, b in zip(jax.tree.leaves(loaded.params), jax.tree.leaves(params), strict=True):
        np.testing.assert_array_equal(a, b)
    x = _images(1, 2)
    np.testing.assert_allclose(loaded.predict(x), model.predict(x), rtol=1e-6)
    # any input size: resized to the network's and back
    assert loaded.predict(np.zeros((1, 24, 40, 3), np.float32)).shape == (1, 24, 40)


def test_tiny_training_run_lowers_loss(tmp_path, fake_source):
    cfg = PretrainConfig(net=TINY_BASE, steps=40, batch_size=4, warmup_steps=2,
                         train_frames=6, val_stride=2, checkpoint_every=40, lr=3e-3,
                         augment=dataclasses.replace(PretrainConfig().augment, noise=0.0))
    model = pretrain(tmp_path, cfg, source=fake_source, name="tiny_base",
                     evaluate_test=False, progress=False)
    rows = [json.loads(r) for r in (tmp_path / "history.jsonl").read_text().splitlines()]
    assert rows[-1]["loss_ema"] < 0.8 * rows[0]["loss_ema"]
    assert model.manifest["training"]["steps"] == 40
    assert isinstance(DepthModel.load(tmp_path / "tiny_base").network.config, BaseNetConfig)


def test_grown_start_computes_the_start_model(tmp_path, fake_source, params):
    """init_from a base network with fewer blocks per stage: the shared weights are copied, the
    new blocks start as identities (so the grown network predicts what the start model does),
    and any other architecture change is refused."""
    DepthModel(NET, params).save(tmp_path / "start", name="start")
    grown = dataclasses.replace(TINY_BASE, stage_blocks=(1, 2, 1, 3))
    cfg = PretrainConfig(net=grown, init_from=str(tmp_path / "start"), steps=1, lr=0.0,
                         warmup_steps=0, batch_size=4, train_frames=6, val_stride=2)
    model = pretrain(tmp_path / "run", cfg, source=fake_source, name="grown",
                     evaluate_test=False, progress=False)
    assert model.network.config == grown
    np.testing.assert_array_equal(model.params["encoder"]["stage3_0"]["Conv_0"]["kernel"],
                                  params["encoder"]["stage3_0"]["Conv_0"]["kernel"])
    assert not np.any(model.params["encoder"]["stage3_2"]["GroupNorm_1"]["scale"])
    x = jnp.asarray(_images(2, 5))
    # separately compiled programs: equal up to float32 rounding, not bit for bit
    np.testing.assert_allclose(model.network.apply(model.params, x), NET.apply(params, x),
                               rtol=1e-5)
    wider = dataclasses.replace(grown, stage_widths=(8, 8, 16, 24))
    with pytest.raises(ValueError, match="init_from"):
        pretrain(tmp_path / "bad", dataclasses.replace(cfg, net=wider), source=fake_source,
                 progress=False)
    fewer = dataclasses.replace(TINY_BASE, stage_blocks=(1, 1, 1, 1), stem_width=8)
    DepthModel(FlaxDepthNetwork(grown), model.params).save(tmp_path / "big", name="big")
    with pytest.raises(ValueError, match="init_from"):
        pretrain(tmp_path / "bad2", dataclasses.replace(cfg, net=fewer,
                                                        init_from=str(tmp_path / "big")),
                 source=fake_source, progress=False)


def _scripted_validation(monkeypatch, scores):
    """pretrain's validation returns these raw AbsRel values in turn (median-scaled 0), so the
    best step is known in advance and is not the last."""
    import gr_jax.models.pretrain as pt
    it = iter(scores)
    monkeypatch.setattr(pt, "validate", lambda *a, **k: {"raw": {"abs_rel": next(it)},
                                                          "median_scaled": {"abs_rel": 0.0}})


def _leaves_equal(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b),
                                                   strict=True))


SELECT = PretrainConfig(net=TINY_BASE, steps=12, batch_size=4, warmup_steps=2, train_frames=6,
                        val_stride=2, checkpoint_every=1, lr=3e-3, val_every=3,
                        select_best=True)


def test_select_best_exports_the_best_val_step(tmp_path, fake_source, monkeypatch):
    _scripted_validation(monkeypatch, [0.5, 0.2, 0.4, 0.3])
    model = pretrain(tmp_path, SELECT, source=fake_source, name="best", evaluate_test=False,
                     progress=False)
    rows = [json.loads(r) for r in (tmp_path / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [3, 6, 9, 12]
    assert model.manifest["training"]["selected_step"] == 6
    best = json.loads((tmp_path / "best_params.json").read_text())
    assert best["step"] == 6 and sorted(p.name for p in tmp_path.glob("best_params_*")) == \
        ["best_params_6.msgpack"]
    saved = checkpoint.load(tmp_path / best["file"], model.params)
    assert _leaves_equal(saved, model.params)
    last = checkpoint.load(tmp_path / "state.msgpack")["params"]
    assert not _leaves_equal(jax.tree.leaves(last), jax.tree.leaves(model.params))


def test_select_best_survives_a_resume_and_skips_non_finite(tmp_path, fake_source, monkeypatch):
    """Stopped after the second validation and resumed: the pick (step 6, before the stop) is
    kept; a NaN validation is never picked."""
    _scripted_validation(monkeypatch, [float("nan"), 0.2, 0.4, 0.3])
    assert pretrain(tmp_path, SELECT, source=fake_source, stop_at=7, evaluate_test=False,
                    progress=False) is None
    assert json.loads((tmp_path / "best_params.json").read_text())["step"] == 6
    model = pretrain(tmp_path, None, resume=True, source=fake_source, name="best",
                     evaluate_test=False, progress=False)
    assert model.manifest["training"]["selected_step"] == 6
