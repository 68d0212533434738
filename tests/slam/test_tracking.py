"""Tracking against a map seeded from one depth frame (no initialiser, no local mapping)."""

import numpy as np
import pytest

from gr_jax.slam import Slam, SlamConfig, TrackingState


def _relative_gt(clip, n):
    T = np.asarray(clip.gt_poses[:n], np.float64)
    return np.linalg.inv(T[0]) @ T


@pytest.mark.parametrize("flow_prior", [True, False])
def test_tracking_from_a_depth_seeded_map(handheld_clip, handheld_gray, flow_prior):
    n = 20
    slam = Slam(handheld_clip.intrinsics, SlamConfig(flow_prior=flow_prior))
    slam.initialize_from_depth(handheld_gray[0], 0.0, np.asarray(handheld_clip[0].depth))
    for i in range(1, n):
        r = slam.track(handheld_gray[i], i / 30.0)
        assert r.state == TrackingState.OK, i
        assert r.n_tracked >= 100
        assert np.all(np.isfinite(r.T_wc))
    gt = _relative_gt(handheld_clip, n)
    _, T, states = slam.trajectory()
    assert np.all(states == TrackingState.OK)
    err = np.linalg.norm(T[:, :3, 3] - gt[:, :3, 3], axis=1)
    travelled = np.linalg.norm(gt[-1, :3, 3])
    assert err.max() < 0.02 + 0.05 * travelled, (err.max(), travelled)
    rot = [np.degrees(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1)))
           for a, b in zip(T, gt, strict=True)]
    assert max(rot) < 1.0



def test_pose_optimizer_translation_information_pads_and_shifts_correctly():
    """The tracker's centre information (padded to its bucket, far from the origin) equals the
    kernel's on the bare observations, and is invariant to where the world origin lies."""
    import jax.numpy as jnp

    from gr_jax.ba import translation_information
    from gr_jax.ba.synthetic import K_DEFAULT, look_at
    from gr_jax.slam.tracking import PoseOptimizer

    rng = np.random.default_rng(2)
    T = look_at(np.array([0.5, -4.0, 0.3]), np.zeros(3))
    X = rng.normal(0, 1.0, (150, 3))
    octave = rng.integers(0, 3, 150)
    w = 1.2 ** (-2.0 * octave)
    opt = PoseOptimizer(K_DEFAULT, SlamConfig(), 500)
    S = opt.translation_information(T, X, octave)
    ref = np.asarray(translation_information(
        *(jnp.asarray(a, jnp.float32) for a in (T, X, np.zeros((150, 2)), K_DEFAULT, w))))
    np.testing.assert_allclose(S, ref, atol=1e-4 * np.abs(ref).max())
    shift = np.array([300.0, -200.0, 50.0])
    T2 = T.copy()
    T2[:3, 3] += shift
    np.testing.assert_allclose(opt.translation_information(T2, X + shift, octave), S,
                               atol=1e-4 * np.abs(ref).max())


@pytest.mark.parametrize("limit, expected", [(0.0, False), (10.0, True), (15.0, False)])
def test_a_turn_past_keyframe_max_rotation_asks_for_a_keyframe(handheld_clip, handheld_gray,
                                                               limit, expected):
    """A frame turned 12 degrees from the last keyframe, every point still tracked: a keyframe
    under a 10-degree limit once keyframe_min_frames passed, not before, not under a 15-degree
    limit, not with the rule off."""
    from gr_jax.slam.tracking import Frame

    slam = Slam(handheld_clip.intrinsics, SlamConfig(keyframe_max_rotation_deg=limit))
    slam.initialize_from_depth(handheld_gray[0], 0.0, np.asarray(handheld_clip[0].depth))
    kf = slam.keyframes[0]
    a = np.radians(12.0)
    turn = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    T = kf.T_wc.copy()
    T[:3, :3] = kf.T_wc[:3, :3] @ turn
    frame = Frame(5, 5 / 30.0, kf.features, kf.point_ids.copy(), T)
    n = int((kf.point_ids >= 0).sum())
    m = slam.cfg.keyframe_min_frames
    assert slam._need_keyframe(frame, n, since=m) is expected
    assert not slam._need_keyframe(frame, n, since=m - 1)
    frame.T_wc = kf.T_wc.copy()  # not turned: no keyframe under any limit
    assert not slam._need_keyframe(frame, n, since=m)


def test_keyframe_max_rotation_rejects_a_negative_limit():
    with pytest.raises(ValueError, match="keyframe_max_rotation_deg"):
        SlamConfig(keyframe_max_rotation_deg=-1.0)
