"""Local mapping kernels: triangulation against a keyframe pair, local BA with a fixed gauge."""

import numpy as np
import pytest

from gr_jax.slam.config import SlamConfig
from gr_jax.slam.frontend import Features
from gr_jax.slam.local_mapping import (
    BundleAdjuster,
    LocalMapper,
    add_checked_points,
    baseline_ratio,
    epipolar_sq,
    fundamental,
    fuse_points,
    prior_ratio,
    triangulate_pair,
)
from gr_jax.slam.map import Map

K = np.array([[256.0, 0, 160], [0, 256, 120], [0, 0, 1]])


def _pose(x, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[:3, 3] = [x, 0.0, 0.0]
    return T


def _scene(n=400, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(3, 6, n)], 1)


def _observe(T_wc, X, desc, noise=0.0, rng=None):
    p = (X - T_wc[:3, 3]) @ T_wc[:3, :3]
    uv = p[:, :2] / p[:, 2:] * 256 + [160, 120]
    if noise:
        uv = uv + noise * rng.standard_normal(uv.shape)
    return Features(uv.astype(np.float32), np.zeros(len(X), np.int32), desc.copy())


def test_epipolar_distance_is_zero_for_true_correspondences():
    X = _scene(20)
    T1, T2 = _pose(0.0), _pose(0.3, 0.05)
    desc = np.zeros((20, 32), np.uint8)
    a, b = _observe(T1, X, desc), _observe(T2, X, desc)
    d = epipolar_sq(fundamental(T1, T2, K), a.uv.astype(np.float64), b.uv.astype(np.float64))
    assert np.max(np.diag(d)) < 1e-6 and np.median(d) > 1.0


def test_triangulate_pair_creates_the_right_points():
    X = _scene()
    rng = np.random.default_rng(1)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    mp = Map()
    T1, T2 = _pose(0.0), _pose(0.4, 0.04)
    kf1 = mp.add_keyframe(0, 0.0, T1, _observe(T1, X, desc), np.full(len(X), -1))
    kf2 = mp.add_keyframe(1, 0.1, T2, _observe(T2, X, desc), np.full(len(X), -1))
    n = triangulate_pair(mp, kf1, kf2, K, SlamConfig())
    assert n > 0.9 * len(X)
    ids, P = mp.all_points()
    f = np.array([mp.obs[i][kf1.id] for i in ids])
    assert np.array_equal(f, [mp.obs[i][kf2.id] for i in ids])  # same point in both views
    np.testing.assert_allclose(P, X[f], atol=1e-4)


def _covisible_map(n_kf: int, seed: int, point_noise: float = 0.0):
    """(map, keyframes, true poses, rng): n_kf keyframes along x, each seeing all 300 points
    (0.3 px pixel noise); the map's points are the true ones plus point_noise metres."""
    X = _scene(300)
    rng = np.random.default_rng(seed)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    poses = [_pose(0.15 * i, 0.02 * i) for i in range(n_kf)]
    mp = Map()
    kfs = [mp.add_keyframe(i, 0.1 * i, T, _observe(T, X, desc, 0.3, rng), np.full(len(X), -1))
           for i, T in enumerate(poses)]
    P = X + point_noise * rng.standard_normal(X.shape) if point_noise else X
    ids = mp.add_points(P, kfs[0], np.arange(len(X)))
    for kf in kfs[1:]:
        for pid, f in zip(ids, range(len(X)), strict=True):
            mp.add_observation(int(pid), kf, f)
    return mp, kfs, poses, rng


def test_local_ba_lowers_the_error_and_holds_fixed_keyframes():
    mp, kfs, poses, rng = _covisible_map(5, 2, point_noise=0.02)
    for kf in kfs[2:]:  # perturb the free ones
        kf.T_wc = kf.T_wc.copy()
        kf.T_wc[:3, 3] += 0.01 * rng.standard_normal(3)
    fixed_before = [kf.T_wc.copy() for kf in kfs[:2]]
    ba = BundleAdjuster(K, SlamConfig())
    info = ba(mp, [2, 3, 4], [0, 1])
    assert info["final_cost"] < 0.5 * info["initial_cost"]
    assert info["final_rmse_px"] < 0.6
    for kf, T in zip(kfs[:2], fixed_before, strict=True):
        assert np.array_equal(kf.T_wc, T)  # bit-identical
    for kf, T in zip(kfs[2:], poses[2:], strict=True):
        assert np.linalg.norm(kf.T_wc[:3, 3] - T[:3, 3]) < 0.01


def test_local_ba_holds_two_keyframes_so_the_scale_cannot_drift():
    """One fixed camera leaves a similarity gauge's scale free; the oldest free keyframe is
    then held too, and the window's scale stays that of the fixed pair."""
    mp, kfs, _, _ = _covisible_map(4, 3)
    held = kfs[1].T_wc.copy()
    BundleAdjuster(K, SlamConfig())(mp, [1, 2, 3], [0])
    assert np.array_equal(kfs[1].T_wc, held)
    baseline = np.linalg.norm(kfs[3].T_wc[:3, 3] - kfs[0].T_wc[:3, 3])
    assert abs(baseline - 0.45) < 0.01  # metres of the true poses


def test_triangulation_rejects_points_whose_distance_contradicts_the_pyramid_level():
    """ORB-SLAM's scale check: a feature seen at level 0 in one keyframe and level 4 in the
    other must be about 1.2^4 times farther from the first camera; equal distances fail."""
    X = _scene(200)
    rng = np.random.default_rng(4)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    mp = Map()
    T1, T2 = _pose(0.0), _pose(0.4, 0.04)
    f1, f2 = _observe(T1, X, desc), _observe(T2, X, desc)
    f2.octave[:100] = 4  # distances to the two cameras are nearly equal: inconsistent
    kf1 = mp.add_keyframe(0, 0.0, T1, f1, np.full(len(X), -1))
    kf2 = mp.add_keyframe(1, 0.1, T2, f2, np.full(len(X), -1))
    n = triangulate_pair(mp, kf1, kf2, K, SlamConfig())
    made = {mp.obs[i][kf1.id] for i in mp.all_points()[0]}
    assert n > 0.9 * 100 and not made & set(range(100))


def test_flow_tracks_triangulate_without_descriptor_matches_and_keep_low_parallax_ones():
    """Tracks (origin: keyframe feature followed by flow) make points even where descriptors
    differ completely (blur); a track with too little parallax is kept for a later keyframe,
    one already tied or with a wrong position is not triangulated."""
    X = _scene(300)
    rng = np.random.default_rng(5)
    X[:50, 2] = 400.0  # far away: parallax below 1 deg from a 0.4 m baseline
    mp = Map()
    T1, T2 = _pose(0.0), _pose(0.4, 0.04)
    f1 = _observe(T1, X, rng.integers(0, 256, (len(X), 32), dtype=np.uint8))
    f2 = _observe(T2, X, rng.integers(0, 256, (len(X), 32), dtype=np.uint8))
    order = rng.permutation(len(X))  # the second keyframe lists its features in another order
    f2 = Features(f2.uv[order], f2.octave[order], f2.desc[order])
    f2.uv[np.flatnonzero(order >= 280)] += 8.0  # 20 tracks that drifted off their point
    kf1 = mp.add_keyframe(0, 0.0, T1, f1, np.full(len(X), -1))
    kf2 = mp.add_keyframe(1, 0.1, T2, f2, np.full(len(X), -1))
    tied = np.flatnonzero(order == 60)
    kf2.point_ids[tied] = mp.add_points(X[60:61], kf1, np.array([60]))  # already a point
    cfg = SlamConfig()
    assert triangulate_pair(mp, kf1, kf2, K, cfg) == 0  # descriptors do not match at all
    origin = np.stack([np.zeros(len(X), np.int64), order], 1)
    n, keep = LocalMapper(K, cfg, BundleAdjuster(K, cfg)).triangulate_tracks(mp, kf2, origin)
    assert n == 300 - 50 - 20 - 1
    ids, P = mp.all_points()
    new = ids[ids != kf2.point_ids[tied][0]]
    f = np.array([mp.obs[i][kf1.id] for i in new])
    np.testing.assert_allclose(P[np.isin(ids, new)], X[f], atol=1e-4)
    assert np.array_equal(order[np.array([mp.obs[i][kf2.id] for i in new])], f)
    assert set(order[keep]) == set(range(50))


def test_fusion_merges_duplicates_and_adds_missing_observations():
    """Three keyframes see one scene; points 0-99 exist twice (made from keyframes 0 and 2
    separately), points 100-199 once and not yet observed by keyframe 2. Fusing keyframe 0's
    points into keyframe 2 leaves one point per scene point, seen by all three keyframes."""
    X = _scene(200) * [0.5, 0.5, 1.0]  # inside every view
    rng = np.random.default_rng(6)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    mp = Map()
    poses = [_pose(0.0), _pose(0.2, 0.02), _pose(0.4, 0.04)]
    kfs = [mp.add_keyframe(i, 0.1 * i, T, _observe(T, X, desc), np.full(len(X), -1))
           for i, T in enumerate(poses)]
    a = mp.add_points(X, kfs[0], np.arange(200))
    for pid, f in zip(a, range(200), strict=True):
        mp.add_observation(int(pid), kfs[1], f)
    mp.add_points(X[:100], kfs[2], np.arange(100))  # duplicates of a[:100]
    n = fuse_points(mp, kfs[2], a, K, SlamConfig(), (320, 240))
    assert n == 200
    ids, P = mp.all_points()
    assert len(ids) == 200
    for pid in ids:
        assert set(mp.obs[pid]) == {0, 1, 2}
        f = mp.obs[pid][0]
        assert mp.obs[pid][1] == f and mp.obs[pid][2] == f
        assert all(mp.keyframes[k].point_ids[f] == pid for k in range(3))
    np.testing.assert_allclose(P, X[[mp.obs[i][0] for i in ids]], atol=1e-9)


def test_fusion_leaves_a_point_whose_descriptor_differs():
    """A projected point lands on a feature with an unrelated descriptor: nothing is fused."""
    X = _scene(100)
    rng = np.random.default_rng(7)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    other = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    mp = Map()
    T1, T2 = _pose(0.0), _pose(0.3, 0.03)
    kf1 = mp.add_keyframe(0, 0.0, T1, _observe(T1, X, desc), np.full(len(X), -1))
    kf2 = mp.add_keyframe(1, 0.1, T2, _observe(T2, X, other), np.full(len(X), -1))
    a = mp.add_points(X, kf1, np.arange(100))
    assert fuse_points(mp, kf2, a, K, SlamConfig(), (320, 240)) == 0
    assert (kf2.point_ids < 0).all()


def test_triangulation_drops_points_far_nearer_than_the_scene():
    """slam.triangulation_min_depth_ratio: matches that triangulate nearer than that fraction
    of a keyframe's median scene depth (what a match one texture period off along the
    epipolar line gives) are dropped; 0 keeps them, and points at the scene's depth stay."""
    rng = np.random.default_rng(8)
    scene = np.stack([rng.uniform(-1.5, 1.5, 200), rng.uniform(-1, 1, 200),
                      rng.uniform(3, 4.5, 200)], 1)
    near = np.stack([rng.uniform(-0.05, 0.1, 30), rng.uniform(-0.05, 0.05, 30),
                     rng.uniform(0.25, 0.35, 30)], 1)  # ~0.1 m: under 0.1 x the ~3.7 m median
    X = np.concatenate([scene, near])
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    T1, T2 = _pose(0.0), _pose(0.12)
    counts = {}
    for ratio in (0.0, 0.1):
        mp = Map()
        f1, f2 = _observe(T1, X, desc), _observe(T2, X, desc)
        kf1 = mp.add_keyframe(0, 0.0, T1, f1, np.full(len(X), -1))
        kf2 = mp.add_keyframe(1, 0.1, T2, f2, np.full(len(X), -1))
        old = np.arange(100)  # the scene the keyframes already map
        for pid, f in zip(mp.add_points(X[old], kf1, old), old, strict=True):
            mp.add_observation(int(pid), kf2, int(f))
        cfg = SlamConfig(triangulation_min_depth_ratio=ratio)
        n = triangulate_pair(mp, kf1, kf2, K, cfg)
        made = {mp.obs[i][kf1.id] for i in mp.all_points()[0]} - set(old.tolist())
        counts[ratio] = (n, len(made & set(range(100, 200))), len(made & set(range(200, 230))))
    assert counts[0.0][2] >= 25  # without the test the near points are made
    assert counts[0.1][2] == 0 and counts[0.1][1] == counts[0.0][1] >= 80
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match="triangulation_min_depth_ratio"):
            SlamConfig(triangulation_min_depth_ratio=bad)


def test_local_ba_holds_observations_with_depth_to_it_and_culls_those_far_off():
    """pRGBD: a keyframe's depth at its features enters BA as ORB-SLAM's virtual right point.
    Over a 2 cm baseline the pixels alone leave the depth of points 3-6 m away loose; with the
    keyframes' depth the points come back to it, and an observation whose depth is twice the
    truth is removed (3-dof chi2)."""
    import dataclasses

    X = _scene(300)
    rng = np.random.default_rng(4)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    poses = [_pose(0.01 * i) for i in range(3)]

    def build(with_depth: bool):
        r = np.random.default_rng(5)
        mp = Map()
        kfs = []
        for i, T in enumerate(poses):
            z = ((X - T[:3, 3]) @ T[:3, :3])[:, 2]
            kfs.append(mp.add_keyframe(i, 0.1 * i, T, _observe(T, X, desc, 0.3, r),
                                       np.full(len(X), -1), depth=z if with_depth else None))
        if with_depth:
            kfs[2].depth[:10] *= 2.0  # ten gross depth readings in the free keyframe
        P = X.copy()
        P[:, 2] *= 1.0 + 0.1 * r.standard_normal(len(X))  # depth off by ~10 %
        ids = mp.add_points(P, kfs[0], np.arange(len(X)))
        for kf in kfs[1:]:
            for pid, f in zip(ids, range(len(X)), strict=True):
                mp.add_observation(int(pid), kf, f)
        return mp, ids

    cfg = dataclasses.replace(SlamConfig(), depth_baseline=0.5)
    errors = {}
    for with_depth in (False, True):
        mp, ids = build(with_depth)
        BundleAdjuster(K, cfg)(mp, [2], [0, 1])
        keep = np.arange(10, len(X))
        errors[with_depth] = np.median(np.abs(mp.xyz[ids[keep], 2] / X[keep, 2] - 1))
        if with_depth:
            culled = [2 not in mp.obs[int(p)] for p in ids]
            assert all(culled[:10]) and not any(culled[10:])
    assert errors[True] < 0.02 and errors[True] < 0.5 * errors[False], errors


def _partner_map():
    """A new keyframe (id 3) and three covisible ones at baselines 0.05, 0.2 and 0.4 m from it,
    scene depth 3-6 m (median about 4.5 m): baseline ratios about 0.011, 0.044 and 0.089. The
    nearest shares the most points, the farthest the fewest."""
    X = _scene(300)
    desc = np.zeros((len(X), 32), np.uint8)
    mp = Map()
    new_T = _pose(0.4)
    others = []
    for i, (x, shared) in enumerate(((0.0, 100), (0.2, 200), (0.35, 300))):
        T = _pose(x)
        others.append((mp.add_keyframe(i, 0.1 * i, T, _observe(T, X, desc),
                                       np.full(len(X), -1)), shared))
    kf = mp.add_keyframe(3, 0.3, new_T, _observe(new_T, X, desc), np.full(len(X), -1))
    ids = mp.add_points(X, kf, np.arange(len(X)))
    for other, shared in others:
        for f in range(shared):
            mp.add_observation(int(ids[f]), other, f)
    return mp, kf


@pytest.mark.parametrize("order", ["covisibility", "baseline"])
def test_triangulation_skips_short_baselines_and_orders_partners(order):
    mp, kf = _partner_map()
    cfg = SlamConfig(triangulation_min_baseline_ratio=0.02, triangulation_order=order)
    got = [k.id for k in LocalMapper(K, cfg, BundleAdjuster(K, cfg))._triangulation_partners(
        mp, kf)]
    # keyframe 2 (baseline 0.05 m) is below the ratio; covisibility order puts keyframe 1
    # (200 shared) before keyframe 0 (100), the baseline order the wider keyframe 0 first
    assert got == ([1, 0] if order == "covisibility" else [0, 1])
    for cfg in (SlamConfig(), SlamConfig(triangulation_min_baseline_ratio=0.0)):
        # the default 0.01 (ORB-SLAM's) keeps keyframe 2 (ratio about 0.011), as 0 does
        assert [k.id for k in LocalMapper(K, cfg, BundleAdjuster(K, cfg))
                ._triangulation_partners(mp, kf)] == [2, 1, 0]
    cfg = SlamConfig(triangulation_min_baseline_ratio=0.012)
    assert 2 not in [k.id for k in LocalMapper(K, cfg, BundleAdjuster(K, cfg))
                     ._triangulation_partners(mp, kf)]


def test_triangulation_settings_are_checked():
    with pytest.raises(ValueError, match="triangulation_order: expected"):
        SlamConfig(triangulation_order="widest")
    with pytest.raises(ValueError, match="triangulation_min_baseline_ratio: expected"):
        SlamConfig(triangulation_min_baseline_ratio=-0.1)


def _depth_in(T, X):
    return ((X - T[:3, 3]) @ T[:3, :3])[:, 2]


def test_prior_ratio_is_the_median_map_units_per_network_metre():
    X = _scene(40)
    mp = Map()
    T = _pose(0.0)
    kf = mp.add_keyframe(0, 0.0, T, _observe(T, X, np.zeros((40, 32), np.uint8)),
                         np.full(40, -1))
    mp.add_points(X[:30], kf, np.arange(30))
    assert np.isnan(prior_ratio(mp, kf))  # no prior depth
    kf.prior_depth = _depth_in(T, X) / 2.5  # the network reads 2.5 map units a metre
    kf.prior_depth[:5] = 0.0  # none there
    kf.prior_depth[5:10] *= 100.0  # gross readings: the median ignores them
    assert prior_ratio(mp, kf) == pytest.approx(2.5, rel=1e-9)
    kf.prior_depth[10:] = 0.0
    assert np.isnan(prior_ratio(mp, kf))  # 5 usable points: fewer than 10
    assert mp.prior_scale() is None
    mp.prior_ratios = [1.0, 4.0, 2.0, 8.0]
    assert mp.prior_scale() == 3.0 and mp.prior_scale(3) == 4.0 and mp.prior_scale(1) == 8.0


def test_the_gate_drops_new_points_far_off_the_networks_depth():
    """scale_prior_gate: a new point whose depth is more than the gate's factor off the prior's
    (network depth x the map's prior scale) in either keyframe is not made; points with no
    prior reading, and those that agree, are; without a prior scale, on a pair wider than
    scale_prior_gate_max_baseline, or where most points are off, the gate does nothing."""
    X = _scene(300, seed=3)
    old = _scene(60, seed=9)  # points the keyframes already map (median depth about 4.5 m)
    rng = np.random.default_rng(2)
    desc = rng.integers(0, 256, (len(X) + len(old), 32), dtype=np.uint8)
    T1, T2 = _pose(0.0), _pose(0.3, 0.04)  # baseline / depth about 0.067
    both = np.concatenate([X, old])

    def made(gate, scale=True, all_off=False, max_drop=0.5, max_baseline=0.08):
        mp = Map()
        ids = np.r_[np.full(len(X), -1), np.arange(len(old))]
        kf1 = mp.add_keyframe(0, 0.0, T1, _observe(T1, both, desc), np.full(len(both), -1))
        kf2 = mp.add_keyframe(1, 0.1, T2, _observe(T2, both, desc), np.full(len(both), -1))
        f_old = np.arange(len(X), len(both))
        for pid, f in zip(mp.add_points(old, kf1, f_old), f_old, strict=True):
            mp.add_observation(int(pid), kf2, int(f))
        assert np.array_equal(kf1.point_ids, ids)
        for kf in (kf1, kf2):
            # right up to the factor 0.5 (2 map units a network metre), +-10 % per point
            kf.prior_depth = 0.5 * _depth_in(kf.T_wc, both) * rng.uniform(0.9, 1.1, len(both))
        kf1.prior_depth[:40] *= 0.5  # the network says twice as near in one keyframe
        kf2.prior_depth[40:80] *= 2.0  # twice as deep in the other
        kf1.prior_depth[80:100] = 0.0  # no reading in either
        kf2.prior_depth[80:100] = 0.0
        if all_off:  # the network reads every point of kf1 twice as near
            kf1.prior_depth *= 0.5
        if scale:
            mp.prior_ratios = [2.0]
        triangulate_pair(mp, kf1, kf2, K, SlamConfig(
            scale_prior_gate=gate, scale_prior_gate_max_drop=max_drop,
            scale_prior_gate_max_baseline=max_baseline))
        return {mp.obs[i][kf1.id] for i in mp.all_points()[0]} - set(f_old.tolist())

    everything = made(0.0)
    assert len(everything) > 280
    gated = made(1.6)
    assert not gated & set(range(80))
    assert set(range(80, 300)) - gated == set(range(80, 300)) - everything
    assert made(1.6, scale=False) == everything
    assert made(1.6, max_baseline=0.06) == everything  # a pair wider than that: not judged
    # off at most points of the pair: the gate stands down, unless told to drop any share
    assert made(1.6, all_off=True) == everything
    assert made(1.6, all_off=True, max_drop=1.0) == set(range(80, 100)) & everything


def test_tracks_the_gate_refuses_go_on_when_told():
    """scale_prior_gate_keep_tracks: the pairs the gate refuses, short of parallax or not, come
    back with the low-parallax ones (to be followed on to a wider baseline); without it they
    are dropped."""
    X = _scene(200, seed=4)
    X[:25] *= 6.0  # far: under min_parallax_deg across the 0.3 baseline (refused below)
    X[100:125] *= 6.0  # far too, and agreeing with the network: low parallax only
    old = _scene(60, seed=9)
    rng = np.random.default_rng(5)
    both = np.concatenate([X, old])
    desc = rng.integers(0, 256, (len(both), 32), dtype=np.uint8)
    T1, T2 = _pose(0.0), _pose(0.3, 0.04)

    def run(keep):
        mp = Map()
        kf1 = mp.add_keyframe(0, 0.0, T1, _observe(T1, both, desc), np.full(len(both), -1))
        kf2 = mp.add_keyframe(1, 0.1, T2, _observe(T2, both, desc), np.full(len(both), -1))
        f_old = np.arange(len(X), len(both))
        for pid, f in zip(mp.add_points(old, kf1, f_old), f_old, strict=True):
            mp.add_observation(int(pid), kf2, int(f))
        for kf in (kf1, kf2):
            kf.prior_depth = 0.5 * _depth_in(kf.T_wc, both)
        kf1.prior_depth[:50] *= 0.5  # off by 2x: refused
        mp.prior_ratios = [2.0]
        i = np.arange(len(X))
        n, low = add_checked_points(mp, kf1, kf2, i, i, K, SlamConfig(
            scale_prior_gate=1.6, scale_prior_gate_keep_tracks=keep))
        made = {mp.obs[p][kf1.id] for p in mp.all_points()[0]} - set(f_old.tolist())
        return n, set(np.flatnonzero(low).tolist()), made

    n0, low0, made0 = run(False)
    n1, low1, made1 = run(True)
    assert n0 == n1 and made0 == made1 and not made0 & set(range(50)) and n0 > 100
    assert set(range(100, 125)) <= low0 and not low0 & set(range(50))
    assert low1 == low0 | set(range(50))


def test_baseline_ratio_takes_the_deeper_keyframes_median():
    X = _scene(200)
    mp = Map()
    T1, T2 = _pose(0.0), _pose(0.45)
    desc = np.zeros((len(X), 32), np.uint8)
    kf1 = mp.add_keyframe(0, 0.0, T1, _observe(T1, X, desc), np.full(len(X), -1))
    kf2 = mp.add_keyframe(1, 0.1, T2, _observe(T2, X, desc), np.full(len(X), -1))
    assert baseline_ratio(mp, kf1, kf2) == np.inf  # no points: no depth to judge by
    mp.add_points(X, kf1, np.arange(len(X)))
    assert baseline_ratio(mp, kf1, kf2) == pytest.approx(0.45 / np.median(X[:, 2]), rel=1e-9)


def test_local_ba_holds_loose_depths_to_the_prior():
    """scale_prior_baseline: over a 2 cm baseline the pixels leave the depth of points 3-6 m
    away loose; the prior (network depth right up to a factor, 10 % noise a point) brings a
    20 % error in the free keyframe's points most of the way back, and without it they stay."""
    X = _scene(300)
    rng = np.random.default_rng(4)
    desc = rng.integers(0, 256, (len(X), 32), dtype=np.uint8)
    poses = [_pose(0.01 * i) for i in range(3)]

    def error(baseline):
        r = np.random.default_rng(5)
        mp = Map()
        kfs = [mp.add_keyframe(i, 0.1 * i, T, _observe(T, X, desc, 0.3, r),
                               np.full(len(X), -1)) for i, T in enumerate(poses)]
        for kf in kfs:
            kf.prior_depth = _depth_in(kf.T_wc, X) / 3.0 * (1 + 0.1 * r.standard_normal(len(X)))
        mp.prior_ratios = [3.0]
        P = X.copy()
        P[:, 2] *= 1.2  # every point 20 % too deep
        ids = mp.add_points(P, kfs[0], np.arange(len(X)))
        for kf in kfs[1:]:
            for pid, f in zip(ids, range(len(X)), strict=True):
                mp.add_observation(int(pid), kf, f)
        cfg = SlamConfig(scale_prior_baseline=baseline)
        BundleAdjuster(K, cfg)(mp, [2], [0, 1])
        assert all(2 in mp.obs[int(p)] for p in ids)  # the 2-dof test: nothing culled
        return float(np.median(np.abs(mp.xyz[ids, 2] / X[:, 2] - 1)))

    off, on = error(0.0), error(0.05)
    assert off > 0.15 and on < 0.5 * off, (off, on)


def test_settings_are_checked():
    for bad in (dict(scale_prior_gate=1.0), dict(scale_prior_gate=0.5),
                dict(scale_prior_baseline=-0.01), dict(scale_prior_baseline=float("nan")),
                dict(scale_prior_gate_max_drop=1.5), dict(scale_prior_gate_max_drop=0.0),
                dict(scale_prior_gate_max_baseline=-0.1), dict(scale_prior_window=-1)):
        with pytest.raises(ValueError, match="scale_prior_baseline >= 0, scale_prior_gate"):
            SlamConfig(**bad)
