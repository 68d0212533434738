"""The motion bridge across a loss (gr_jax/slam/bridge.py): the flow rotation, dead reckoning,
the Sim3 that places a new map, and a run whose new map it places."""

import numpy as np
import pytest

from gr_jax.eval.trajectory import ate
from gr_jax.geometry.poses_np import rotation_angle
from gr_jax.slam import Slam, SlamConfig, TrackingState
from gr_jax.slam.bridge import Bridge, flow_rotation

K = np.array([[250.0, 0, 160], [0, 250.0, 120], [0, 0, 1]])


def rot(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    x = np.radians(deg)
    A = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(x) * A + (1 - np.cos(x)) * A @ A


def rotation_flow(R_21, H=240, W=320):
    """Flow [H, W, 2] of a pure rotation R_21 (camera 1 -> 2): p2 ~ K R K^-1 p1."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    p = np.stack([u, v, np.ones_like(u)], -1) @ (K @ R_21 @ np.linalg.inv(K)).T
    return np.stack([p[..., 0] / p[..., 2] - u, p[..., 1] / p[..., 2] - v], -1).astype(np.float32)


@pytest.mark.parametrize("axis,deg", [((0, 1, 0), 5.0), ((1, 0.3, 0.1), 3.0), ((0, 0, 1), 2.0)])
def test_flow_rotation_recovers_a_pure_rotation(axis, deg):
    R = rot(axis, deg)
    est = flow_rotation(rotation_flow(R), np.ones((240, 320), bool), K)
    # float32 flow at ~10 px carries ~1e-6 px of rounding: far below 0.01 degrees
    assert np.degrees(rotation_angle(est.T @ R)) < 0.01


def test_flow_rotation_trims_outliers_and_needs_enough_pixels():
    R = rot((0.2, 1, 0), 4.0)
    F = rotation_flow(R)
    rng = np.random.default_rng(0)
    bad = rng.random(F.shape[:2]) < 0.15
    F[bad] += rng.uniform(-30, 30, (int(bad.sum()), 2)).astype(np.float32)
    est = flow_rotation(F, np.ones(F.shape[:2], bool), K)
    # 15 % of pixels off by up to 30 px: one untrimmed Kabsch fit is 0.1 degrees off here, the
    # trimmed fit drops them and is exact to float rounding
    assert np.degrees(rotation_angle(est.T @ R)) < 0.01
    ok = np.zeros(F.shape[:2], bool)
    ok[:16, :16] = True  # 4 of the sampled pixels
    assert flow_rotation(F, ok, K) is None


def test_flow_rotation_ignores_bare_pixels():
    """A black frame's zero flow passes the forward-backward check; without gradient under
    it, it gives no rotation (None), not the identity."""
    F = np.zeros((240, 320, 2), np.float32)
    ok = np.ones((240, 320), bool)
    np.testing.assert_allclose(flow_rotation(F, ok, K), np.eye(3), atol=1e-12)
    assert flow_rotation(F, ok, K, image=np.zeros((240, 320), np.uint8)) is None
    img = (np.indices((240, 320)).sum(0) * 7 % 256).astype(np.uint8)  # textured everywhere
    R = rot((0, 1, 0.2), 3.0)
    est = flow_rotation(rotation_flow(R), ok, K, image=img)
    assert np.degrees(rotation_angle(est.T @ R)) < 0.01


def test_bridge_dead_reckons_and_places_a_new_map():
    T0 = np.eye(4)
    T0[:3, :3] = rot((1, 0.5, 0), 30.0)  # camera-to-world, not the identity
    T0[:3, 3] = [1.0, 2.0, 0.5]
    v = np.array([0.1, 0.0, 0.0])
    omega = rot((1, 0, 0), 2.0)
    b = Bridge(index=3, poses={10: T0}, velocity=v, omega=omega, depth=2.5)
    R = rot((0, 1, 0), 4.0)  # about another axis than omega: the order matters
    b.step(11, R)
    b.step(12, None)  # no flow rotation: the last tracked step's
    T12 = b.poses[12]
    np.testing.assert_allclose(T12[:3, 3], T0[:3, 3] + 2 * v, atol=1e-12)
    # bearings turn by R, then by omega: R_cw(12) = omega R R_cw(10)
    np.testing.assert_allclose(T12[:3, :3].T, omega @ R @ T0[:3, :3].T, atol=1e-12)
    T_01 = np.eye(4)
    T_01[:3, 3] = [0.5, 0, 0]  # the new map's second keyframe, median depth 1 in its first
    s, Rs, t = b.sim3(11, 12, T_01, 1.0, "depth")
    assert s == pytest.approx(2.5)
    np.testing.assert_allclose(Rs, b.poses[11][:3, :3])
    np.testing.assert_allclose(t, b.poses[11][:3, 3])
    s, _, _ = b.sim3(11, 12, T_01, 1.0, "speed")
    assert s == pytest.approx(0.1 / 0.5)
    assert b.sim3(9, 12, T_01, 1.0, "depth") is None  # a frame the bridge did not pose
    assert b.sim3(11, 12, np.eye(4), 1.0, "speed") is None  # no baseline
    assert b.sim3(11, 12, T_01, 0.0, "depth") is None


def test_config_validates_the_bridge():
    with pytest.raises(ValueError, match="bridge_max_frames"):
        SlamConfig(bridge_max_frames=-1)
    with pytest.raises(ValueError, match="bridge_scale"):
        SlamConfig(bridge_scale="metric")


def dark_spell_run(clip, gray, **kw):
    """The dark spell of test_failure's new-map tests (frames 30-37 black, a new map after 5
    lost frames, the 30-frame map kept), map alignment by relocalisation off unless kw says."""
    slam = Slam(clip.intrinsics, SlamConfig(**{"reinit_after_lost": 5,
                                               "reinit_max_keyframes": 0, "align_maps": 0,
                                               **kw}))
    for i in range(60):
        img = np.zeros_like(gray[i]) if 30 <= i < 38 else gray[i]
        slam.track(img, clip.timestamps[i])
    return slam


def test_a_new_map_is_placed_by_the_bridge(handheld_clip, handheld_gray):
    """With the bridge on, the new map after the dark spell is placed in the first map's frame
    and scale by motion alone: its frames report map id 0 and one Sim3 fits the whole run far
    better than it fits the two unrelated maps of the same run with the bridge off."""
    gt = np.asarray(handheld_clip.gt_poses)

    def whole_ate(slam):
        _, T, st = slam.trajectory()
        ok = st == TrackingState.OK
        assert ok[38:].any() and np.all(np.isfinite(T))
        return ate(T[ok], gt[ok])["rmse"], slam.map_ids()[ok]

    off, ids_off = whole_ate(dark_spell_run(handheld_clip, handheld_gray, bridge_max_frames=0))
    slam = dark_spell_run(handheld_clip, handheld_gray, bridge_max_frames=30)
    on, ids_on = whole_ate(slam)
    (al,) = slam.alignments
    assert al["kind"] == "motion" and al["to_map"] == 0 and al["frame"] >= 38
    assert set(ids_off) == {0, 1} and set(ids_on) == {0}
    assert on < 0.5 * off, (on, off)


def test_a_bridge_longer_than_bridge_max_frames_is_dropped(handheld_clip, handheld_gray):
    """The dark spell lasts 8 frames and the new map starts later still: a bridge of 5 frames
    has been dropped by then, and the new map stands alone (map id 1)."""
    slam = dark_spell_run(handheld_clip, handheld_gray, bridge_max_frames=5)
    assert slam.alignments == []
    _, _, st = slam.trajectory()
    ids = slam.map_ids()
    assert set(ids[38:][st[38:] == TrackingState.OK]) == {1}


def test_a_relocalisation_replaces_the_placement_and_leaves_the_old_map(handheld_clip,
                                                                       handheld_gray):
    """Bridge and relocalisation both on: the new map is placed by motion first, then moved
    again when a keyframe relocalises in the first map; the motion entry says it was
    replaced. The first map's frames, which carry the same map id, are left as they were:
    their poses equal those of a run without the bridge, and the second move (whose Sim3
    rescales the points handed over late, `Slam._apply_sim3`) counts them out of the map it
    moves."""
    on = dark_spell_run(handheld_clip, handheld_gray, bridge_max_frames=30, align_maps=2)
    off = dark_spell_run(handheld_clip, handheld_gray, bridge_max_frames=0, align_maps=2)
    assert [a["kind"] for a in on.alignments] == ["motion", "relocalisation"]
    assert on.alignments[0]["replaced"] is True
    _, T_on, st = on.trajectory()
    _, T_off, _ = off.trajectory()
    # the same program on the same frames up to the loss
    np.testing.assert_allclose(T_on[:30], T_off[:30], atol=1e-9)
    ok = st == TrackingState.OK
    ids = on.map_ids()
    assert set(ids[ok]) == {0}
    mine = [on._in_current_map(i) for i in range(len(ids))]
    assert not any(mine[:30]) and any(mine[38:])
    assert ate(T_on[ok], np.asarray(handheld_clip.gt_poses)[ok])["rmse"] < 0.05


def test_as_rgb_takes_the_image_kinds_track_takes():
    from gr_jax.slam.bridge import as_rgb
    g = np.array([[0, 255], [51, 102]], np.uint8)
    out = as_rgb(g)
    assert out.shape == (2, 2, 3) and out.dtype == np.float32
    np.testing.assert_allclose(out[..., 1], g / 255.0, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(as_rgb(g[..., None]), out)
    f = np.array([[[0.5, np.nan, 2.0]]], np.float64)
    np.testing.assert_array_equal(as_rgb(f), np.array([[[0.5, 0.0, 1.0]]], np.float32))


def test_network_ratio_samples_the_prior_at_any_resolution():
    """The map's units per network metre: z / the prior's depth at the observed pixels, with a
    prior at half the camera's resolution; fewer than 10 usable points give nan."""
    from gr_jax.geometry.camera import Intrinsics
    intr = Intrinsics(250.0, 250.0, 160.0, 120.0, 320, 240)
    depth = np.full((120, 160), 2.0, np.float32)
    depth[:, 80:] = 4.0  # right half of the image 4 m away
    slam = Slam(intr, SlamConfig(bridge_scale="cnn", scale_prior_gate=0.0),
                depth_prior=lambda im: depth)
    image = np.zeros((240, 320), np.uint8)
    # 20 points in the left half of the prior (camera u 100-157.5: its columns 50-78), where
    # pixels not rescaled would read the right half's 4 m; 5 in its right half
    uv = np.array([[100.0 + 3 * k, 100.0] for k in range(20)] + [[300.0, 5.0]] * 5)
    z = np.r_[np.full(20, 3.0), np.full(5, 6.0)]  # 3 map units at 2 m, 6 at 4 m: 1.5 / m
    assert slam._network_ratio(image, z, uv) == pytest.approx(1.5, rel=1e-12)
    assert np.isnan(slam._network_ratio(image, z[:9], uv[:9]))
    assert np.isnan(slam._network_ratio(None, z, uv))


def test_cnn_scale_places_a_new_map_at_the_first_maps_scale(handheld_clip, handheld_gray):
    """bridge_scale "cnn" with a depth prior that is right up to one factor (true depth x 1.7,
    looked up by image): the placed map gets the first map's scale, so one Sim3 fitted to
    each side of the dark spell gives about the same scale; a prior that reads the frames
    after the spell twice as deep places the same map at twice the scale."""
    gt = np.asarray(handheld_clip.gt_poses)
    depth = {handheld_gray[i].tobytes(): (i, 1.7 * np.asarray(handheld_clip[i].depth))
             for i in range(len(handheld_gray))}

    def run(after_factor):
        seen = []

        def prior(image):
            assert image.shape == (240, 320, 3) and image.dtype == np.float32
            i, d = depth[np.round(image[..., 0] * 255).astype(np.uint8).tobytes()]
            seen.append(i)
            return d * (after_factor if i >= 38 else 1.0)

        slam = Slam(handheld_clip.intrinsics, SlamConfig(
            reinit_after_lost=5, reinit_max_keyframes=0, align_maps=0, bridge_max_frames=30,
            bridge_scale="cnn", scale_prior_gate=0.0), depth_prior=prior)
        for i in range(60):
            img = np.zeros_like(handheld_gray[i]) if 30 <= i < 38 else handheld_gray[i]
            slam.track(img, handheld_clip.timestamps[i])
        (al,) = slam.alignments
        _, _, st = slam.trajectory()
        last_ok = int(np.flatnonzero(st[:30] == TrackingState.OK)[-1])
        # asked twice: the last tracked frame before the spell, then the frame the new map's
        # second keyframe is (where it is placed)
        assert al["kind"] == "motion" and seen == [last_ok, al["frame"]] and al["frame"] >= 38
        return slam, al["scale"]

    slam, scale = run(1.0)
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    before, after = ok & (np.arange(60) < 30), ok & (np.arange(60) >= 38)
    assert before.sum() >= 20 and after.sum() >= 10
    s0 = ate(T[before], gt[before])["scale"]
    s1 = ate(T[after], gt[after])["scale"]
    # the map points' depth error (a few %), drift and the two Sim3 fits bound the agreement
    assert abs(np.log(s1 / s0)) < 0.2, (s0, s1)
    # everything up to the placement is the same run: the scale follows the prior exactly
    assert run(2.0)[1] == pytest.approx(2.0 * scale, rel=1e-9)


def test_cnn_scale_with_a_missing_model_fails_at_construction():
    """Not at the first loss, minutes into a run."""
    from gr_jax.geometry.camera import Intrinsics
    intr = Intrinsics(250.0, 250.0, 160.0, 120.0, 320, 240)
    with pytest.raises(FileNotFoundError, match="no_such_model"):
        Slam(intr, SlamConfig(bridge_scale="cnn", bridge_model="no_such_model"))
