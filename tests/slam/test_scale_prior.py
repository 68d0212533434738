"""The monocular scale prior (slam.scale_prior_*) in the system: keyframes' prior depth read
from their images, the map's prior scale, and its move with the map (the kernels' tests are in
test_local_mapping.py)."""

import numpy as np

from gr_jax.eval.trajectory import ate
from gr_jax.slam import Slam, SlamConfig
from gr_jax.slam.system import TrackingState


def test_a_similarity_moves_the_prior_scale_with_the_map():
    from gr_jax.geometry.camera import Intrinsics
    slam = Slam(Intrinsics(250.0, 250.0, 160.0, 120.0, 320, 240), SlamConfig())
    slam.map.prior_ratios = [1.0, 3.0]
    slam._apply_sim3(2.0, np.eye(3), np.zeros(3), None)
    assert slam.map.prior_ratios == [2.0, 6.0]


def _true_depth_prior(clip, gray, factor: float):
    """({grey frame bytes: factor x its true depth}, a depth prior that looks a frame up by
    the grey image the SLAM hands it)."""
    depth = {gray[i].tobytes(): factor * np.asarray(clip[i].depth) for i in range(len(gray))}

    def prior(image):
        return depth[np.round(image[..., 0] * 255).astype(np.uint8).tobytes()]

    return depth, prior


def test_the_slam_scales_keyframes_prior_to_its_map(handheld_clip, handheld_gray):
    """With a prior that is true depth x 1.7, every keyframe but the first (the initialiser's
    reference, whose image is gone) gets a prior depth read from its own image, and the map's
    prior scale is its units per network metre: 1 / (1.7 x the Sim3 scale that takes the
    estimate to the truth), to the map's depth error and drift."""
    depth, prior = _true_depth_prior(handheld_clip, handheld_gray, 1.7)
    slam = Slam(handheld_clip.intrinsics, SlamConfig(scale_prior_gate=1.6), depth_prior=prior)
    for i in range(60):
        slam.track(handheld_gray[i], handheld_clip.timestamps[i])
    kfs = sorted(slam.map.keyframes.values(), key=lambda k: k.frame_index)
    assert len(kfs) >= 4 and kfs[0].prior_depth is None
    for kf in kfs[1:]:
        z = depth[handheld_gray[kf.frame_index].tobytes()]
        uv = np.floor(kf.features.uv.astype(np.float64) + 0.5).astype(int)  # the pixel holding it
        want = z[uv[:, 1], uv[:, 0]]
        want = np.where((want >= 0.1) & (want <= 10.0), want, 0.0)  # slam.depth_min / max
        np.testing.assert_allclose(kf.prior_depth, want, rtol=1e-6)
    assert len(slam.map.prior_ratios) == len(kfs) - 1
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    assert ok.mean() > 0.9
    s = ate(T[ok], np.asarray(handheld_clip.gt_poses)[ok])["scale"]
    assert abs(np.log(slam.map.prior_scale() * 1.7 * s)) < 0.1, (slam.map.prior_scale(), s)


def test_prgbd_asks_no_network_for_a_prior(handheld_clip, handheld_gray):
    """With depth input the depth fixes the scale: a pRGBD Slam reads no prior depth (the
    network is never called) and its map keeps no prior ratios."""
    def prior(image):
        raise AssertionError("the scale prior's network was asked in pRGBD")

    slam = Slam(handheld_clip.intrinsics, SlamConfig(mode="prgbd"), depth_prior=prior)
    for i in range(20):
        slam.track(handheld_gray[i], handheld_clip.timestamps[i],
                   depth=np.asarray(handheld_clip[i].depth))
    assert len(slam.map.keyframes) >= 2
    assert all(kf.prior_depth is None for kf in slam.map.keyframes.values())
    assert slam.map.prior_ratios == []


def _seed_case(cfg, tied: int = 0, ratios=(2.0,)):
    """A Slam with a constant prior and one keyframe of 100 features at a known pose, `tied` of
    them tied to points; its prior depth 0 (none) at every fifth feature."""
    from gr_jax.geometry.camera import Intrinsics
    from gr_jax.slam.frontend import Features
    rng = np.random.default_rng(0)
    slam = Slam(Intrinsics(250.0, 250.0, 160.0, 120.0, 320, 240), cfg,
                depth_prior=lambda im: np.full((240, 320), 3.0, np.float32))
    slam.map.prior_ratios = list(ratios)
    N = 100
    feats = Features(rng.uniform([0, 0], [320, 240], (N, 2)).astype(np.float32),
                     np.zeros(N, np.int32), rng.integers(0, 256, (N, 32), dtype=np.uint8))
    T_wc = np.eye(4)
    T_wc[:3, :3] = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])
    T_wc[:3, 3] = [1.0, 2.0, 0.5]
    kf = slam.map.add_keyframe(0, 0.0, T_wc, feats, np.full(N, -1, np.int64))
    if tied:
        slam.map.add_points(np.tile([5.0, 2.0, 0.5], (tied, 1)), kf, np.arange(tied))
    kf.prior_depth = np.where(np.arange(N) % 5 == 0, 0.0, 1.0 + np.arange(N) / 50.0)
    return slam, kf


def test_a_thin_keyframe_seeds_points_at_the_scaled_prior_depth():
    """slam.seed_prior_below: a keyframe tying fewer features than that makes a point of each
    untied one with a prior depth, at the map's prior scale times the network's depth along
    its ray; they are on probation like triangulated points."""
    slam, kf = _seed_case(SlamConfig(seed_prior_below=50), tied=10)
    n = slam.mapper.seed_from_prior(slam.map, kf)
    want = np.flatnonzero((np.arange(100) >= 10) & (kf.prior_depth > 0))
    assert n == want.size
    no_depth = np.flatnonzero((np.arange(100) >= 10) & (kf.prior_depth == 0))
    assert np.all(kf.point_ids[want] >= 0) and np.all(kf.point_ids[no_depth] < 0)
    pid = kf.point_ids[want]
    Xc = (slam.map.xyz[pid] - kf.T_wc[:3, 3]) @ kf.T_wc[:3, :3]  # world -> camera
    np.testing.assert_allclose(Xc[:, 2], 2.0 * kf.prior_depth[want], rtol=1e-9)
    uv = Xc[:, :2] / Xc[:, 2:] * 250.0 + [160.0, 120.0]
    np.testing.assert_allclose(uv, kf.features.uv[want], atol=1e-3)
    assert set(pid.tolist()) <= set(slam.map.recent)


def test_seeding_waits_for_a_thin_keyframe_and_a_prior_scale():
    """No points from the prior where the keyframe ties enough, where the map has no prior
    scale yet, for a keyframe with depth input (pRGBD), or with seeding off (the default)."""
    for cfg, tied, ratios, depth in ((SlamConfig(seed_prior_below=50), 50, (2.0,), False),
                                     (SlamConfig(seed_prior_below=50), 0, (), False),
                                     (SlamConfig(seed_prior_below=50), 0, (2.0,), True),
                                     (SlamConfig(), 0, (2.0,), False)):
        slam, kf = _seed_case(cfg, tied, ratios)
        if depth:
            kf.depth = np.ones(100)
        before = slam.map.size
        assert slam.mapper.seed_from_prior(slam.map, kf) == 0 and slam.map.size == before


def test_seed_prior_below_must_not_be_negative():
    import pytest
    with pytest.raises(ValueError, match="seed_prior_below"):
        SlamConfig(seed_prior_below=-1)


def test_a_run_that_seeds_every_keyframe_keeps_its_map_consistent(handheld_clip, handheld_gray):
    """Seeding on every keyframe (seed_prior_below above any count) with a prior that is true
    depth x 1.7: every keyframe seeds, each seeded point is observed by the keyframe that
    made it, and the run tracks with the accuracy of an unseeded one."""
    _, prior = _true_depth_prior(handheld_clip, handheld_gray, 1.7)
    slam = Slam(handheld_clip.intrinsics, SlamConfig(seed_prior_below=100000), depth_prior=prior)
    for i in range(60):
        slam.track(handheld_gray[i], handheld_clip.timestamps[i])
    seeded = [s["seeded"] for s in slam.mapper.stats]
    assert len(seeded) >= 3 and all(n > 0 for n in seeded), seeded
    for kf in slam.map.keyframes.values():
        for f in np.flatnonzero(kf.point_ids >= 0):
            pid = kf.point_ids[f]
            assert slam.map.valid[pid] and slam.map.obs[pid].get(kf.id) == f
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    assert ok.mean() > 0.9
    gt = np.asarray(handheld_clip.gt_poses)
    assert ate(T[ok], gt[ok])["rmse"] < 0.02  # 0.0045 m seeded, 0.0047 unseeded, when written
