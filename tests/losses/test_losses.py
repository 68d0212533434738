import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.losses import (
    LossConfig,
    LossInputs,
    map_point_loss,
    smoothness_loss,
)
from gr_jax.losses import depth_consistency_loss as _consistency
from gr_jax.losses import photometric_loss as _photometric
from gr_jax.losses import total_loss as _total_loss

EPS = float(np.finfo(np.float32).eps)

# jitted once per shape: eager evaluation compiles every primitive separately (slow on CI)
total_loss = jax.jit(_total_loss, static_argnums=1)
depth_consistency_loss = jax.jit(_consistency, static_argnums=4)
photometric_loss = jax.jit(_photometric)


def _inputs(intr, s, depth_scale=1.0, n_points=40, seed=0):
    """Loss inputs of the plane snippet; depth_scale corrupts the target depth only."""
    rng = np.random.default_rng(seed)
    H, W = s["d_t"].shape
    uv = np.stack([rng.uniform(2, W - 3, n_points), rng.uniform(2, H - 3, n_points)], -1)
    ui, vi = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    uv = np.stack([ui, vi], -1).astype(np.float32)
    mask = np.ones(n_points, bool)
    mask[-5:] = False  # padding
    return LossInputs(
        target=jnp.asarray(s["rgb_t"])[None],
        sources=jnp.asarray(s["rgb_s"])[None],
        depth=jnp.asarray(s["d_t"] * depth_scale)[None],
        source_depths=jnp.asarray(s["d_s"])[None],
        T_src_tgt=jnp.asarray(s["T_src_tgt"])[None],
        K=intr.K,
        mp_uv=jnp.asarray(uv)[None],
        mp_depth=jnp.asarray(s["d_t"][vi, ui])[None],
        mp_mask=jnp.asarray(mask)[None],
    )


def test_each_loss_near_zero_at_ground_truth_and_grows_with_error(intr, plane_snippet):
    cfg = LossConfig()
    _, gt = total_loss(_inputs(intr, plane_snippet), cfg)
    _, bad = total_loss(_inputs(intr, plane_snippet, depth_scale=1.3), cfg)
    assert float(gt["photometric"]) < 0.01
    assert float(gt["map_point"]) < 1e-5
    assert float(gt["consistency"]) < 1e-4
    for name in ("photometric", "map_point", "consistency"):
        assert float(bad[name]) > 5 * float(gt[name]) + 1e-3, name


def test_smoothness_zero_for_constant_and_edge_aware():
    img = jnp.zeros((1, 8, 8, 3))
    assert float(smoothness_loss(jnp.full((1, 8, 8), 2.0), img)) == 0.0
    depth = jnp.where(jnp.arange(8) < 4, 1.0, 3.0)[None, None, :].repeat(8, 1)
    flat = smoothness_loss(depth, img)
    edge_img = jnp.where(jnp.arange(8) < 4, 0.0, 1.0)[None, None, :, None].repeat(8, 1)
    edge_img = jnp.repeat(edge_img, 3, -1)
    assert float(smoothness_loss(depth, edge_img)) < 0.5 * float(flat)
    # mean normalization: scaling depth leaves the loss unchanged
    np.testing.assert_allclose(smoothness_loss(depth * 5, img), flat, rtol=1e-5)


def test_per_pixel_min_picks_unoccluded_source(intr, plane_snippet):
    s = dict(plane_snippet)
    d_s = s["d_s"].copy()
    d_s[0, 10:40, 10:50] = 1.5  # an occluder in front of the plane seen only by source 0
    rgb_s = s["rgb_s"].copy()
    rgb_s[0, 10:40, 10:50] = [1.0, 0.0, 0.0]
    s["d_s"], s["rgb_s"] = d_s, rgb_s
    x = _inputs(intr, s)
    c_min = depth_consistency_loss(x.depth, x.source_depths, x.T_src_tgt, x.K, "min")
    c_mean = depth_consistency_loss(x.depth, x.source_depths, x.T_src_tgt, x.K, "mean")
    assert float(c_min) < 1e-3 < float(c_mean)
    p_occ = photometric_loss(x.target, x.sources, x.depth, x.T_src_tgt, x.K)
    p_one = photometric_loss(x.target, x.sources[:, :1], x.depth, x.T_src_tgt[:, :1], x.K)
    assert float(p_occ) < 0.02 < float(p_one)


def test_registry_toggle_changes_total_by_weighted_term(intr, plane_snippet):
    x = _inputs(intr, plane_snippet, depth_scale=1.2)
    full = LossConfig()
    total, terms = total_loss(x, full)
    # Within one program the total is the weighted sum of the terms it reports (a few ulps).
    # Across the two programs (one per config) a term is the same mean over the H x W pixels,
    # equal up to summation order: n eps relative. (Differencing the two float32 totals would
    # leave small weighted terms below the totals' rounding.)
    n_eps = x.depth[0].size * EPS
    weighted = lambda cfg, t: sum(w * t[k] for k, w in cfg.weights if w != 0.0)
    np.testing.assert_allclose(total, weighted(full, terms), rtol=16 * EPS)
    for name, _ in full.weights:
        dropped = LossConfig.from_dict({"weights": {k: v for k, v in full.weights if k != name}})
        total_wo, terms_wo = total_loss(x, dropped)
        assert set(terms_wo) == set(terms) - {name}
        for k in terms_wo:
            np.testing.assert_allclose(terms_wo[k], terms[k], rtol=n_eps, err_msg=k)
        np.testing.assert_allclose(total_wo, weighted(dropped, terms_wo), rtol=16 * EPS)
    zeroed = dataclasses.replace(full, weights=tuple((k, 0.0) for k, _ in full.weights))
    assert float(total_loss(x, zeroed)[0]) == 0.0


def test_unknown_term_raises():
    with pytest.raises(ValueError, match="unknown"):
        LossConfig.from_dict({"weights": {"photometric": 1.0, "sharpness": 1.0}})


def test_gradients_finite_with_invalid_pixels(intr, plane_snippet):
    x = _inputs(intr, plane_snippet, depth_scale=1.1)
    depth = x.depth.at[0, 0:5, 0:5].set(0.0).at[0, 20, 20].set(jnp.nan)
    src_d = x.source_depths.at[0, 1, 3:9, 3:9].set(0.0)
    cfg = LossConfig(automask=True)

    def f(d, sd):
        return total_loss(dataclasses.replace(x, depth=d, source_depths=sd), cfg)[0]

    val, (gd, gs) = jax.jit(jax.value_and_grad(f, argnums=(0, 1)))(depth, src_d)
    assert np.isfinite(float(val))
    assert np.isfinite(np.asarray(gd)).all() and np.isfinite(np.asarray(gs)).all()
    assert float(jnp.abs(gd).sum()) > 0


def test_map_point_loss_hand_computed():
    depth = jnp.full((1, 4, 4), 2.0)
    uv = jnp.array([[[1.0, 1.0], [2.0, 2.0], [0.0, 0.0]]])
    d = jnp.array([[1.5, 3.0, 100.0]])
    m = jnp.array([[True, True, False]])
    np.testing.assert_allclose(map_point_loss(depth, uv, d, m), 0.75)


def test_padding_sources_are_ignored(intr, plane_snippet):
    x = _inputs(intr, plane_snippet, depth_scale=1.2)
    one = dataclasses.replace(x, sources=x.sources[:, :1], source_depths=x.source_depths[:, :1],
                              T_src_tgt=x.T_src_tgt[:, :1])
    # second source replaced by the target itself (identity pose) but masked as padding
    padded = dataclasses.replace(
        one,
        sources=jnp.concatenate([one.sources, x.target[:, None]], 1),
        source_depths=jnp.concatenate([one.source_depths, x.depth[:, None]], 1),
        T_src_tgt=jnp.concatenate([one.T_src_tgt, jnp.eye(4)[None, None]], 1),
        source_mask=jnp.array([[True, False]]),
    )
    cfg = LossConfig(automask=True)
    a, ta = total_loss(one, cfg)
    b, tb = total_loss(padded, cfg)
    # two programs (different shapes): the same per-pixel values, possibly summed in another
    # order over the H x W pixels, n eps relative
    np.testing.assert_allclose(float(a), float(b), rtol=x.depth[0].size * EPS)
