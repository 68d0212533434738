"""Two-frame initialisation: model scores and selection, reconstruction, the Slam state."""

import numpy as np
import pytest

from gr_jax.slam import Slam, SlamConfig, TrackingState
from gr_jax.slam.initializer import reconstruct, score_fundamental, score_homography

K = np.array([[256.0, 0, 160], [0, 256, 120], [0, 0, 1]])


def _views(points, T_21, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    p2 = points @ T_21[:3, :3].T + T_21[:3, 3]
    x1 = points[:, :2] / points[:, 2:] * 256 + [160, 120]
    x2 = p2[:, :2] / p2[:, 2:] * 256 + [160, 120]
    return x1 + noise * rng.standard_normal(x1.shape), x2 + noise * rng.standard_normal(x2.shape)


def _motion(angle=0.05, t=(0.3, 0.05, 0.05)):
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[:3, 3] = t
    return T


def test_general_scene_picks_the_essential_matrix_and_recovers_motion():
    rng = np.random.default_rng(0)
    X = np.stack([rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300),
                  rng.uniform(2, 6, 300)], 1)
    T = _motion()
    x1, x2 = _views(X, T, noise=0.5)
    res = reconstruct(x1, x2, K, SlamConfig())
    assert res is not None and res.model == "E"
    assert res.good.mean() > 0.85
    t_true = T[:3, 3] / np.linalg.norm(T[:3, 3])
    assert np.degrees(np.arccos(np.clip(res.T_21[:3, 3] @ t_true, -1, 1))) < 2.0
    R_err = res.T_21[:3, :3].T @ T[:3, :3]
    assert np.degrees(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))) < 0.3
    # points come back up to the monocular scale (two-view estimate, before any BA)
    s = np.median(X[res.good, 2] / res.points[res.good, 2])
    rel = np.linalg.norm(res.points[res.good] * s - X[res.good], axis=1) / X[res.good, 2]
    assert np.median(rel) < 0.04  # depth noise at 0.5 px: z sigma / (f b) ~ 2.6 % at 4 m


def test_planar_scene_scores_the_homography_higher():
    rng = np.random.default_rng(1)
    X = np.stack([rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300), np.full(300, 4.0)], 1)
    x1, x2 = _views(X, _motion(), noise=0.5)
    import cv2
    H, _ = cv2.findHomography(x1, x2, cv2.RANSAC, 2.5)
    E, _ = cv2.findEssentialMat(x1, x2, K, cv2.RANSAC, 0.999, 2.0)
    sH, _ = score_homography(H, x1, x2, 1.0)
    sF, _ = score_fundamental(np.linalg.inv(K).T @ E @ np.linalg.inv(K), x1, x2, 1.0)
    assert sH / (sH + sF) > SlamConfig().init_homography_ratio
    # the pair has ~4 deg of parallax (0.3 m at 4 m): below the default gate of 5
    res = reconstruct(x1, x2, K, SlamConfig(init_min_parallax_deg=3.0))
    assert res is not None and res.model == "H"
    t_true = _motion()[:3, 3] / np.linalg.norm(_motion()[:3, 3])
    assert np.degrees(np.arccos(np.clip(res.T_21[:3, 3] @ t_true, -1, 1))) < 5.0


def test_pure_rotation_does_not_initialise():
    rng = np.random.default_rng(2)
    X = np.stack([rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300),
                  rng.uniform(2, 6, 300)], 1)
    x1, x2 = _views(X, _motion(angle=0.08, t=(0, 0, 0)), noise=0.5)
    assert reconstruct(x1, x2, K, SlamConfig()) is None


def test_textureless_clip_stays_not_initialised(handheld_clip):
    slam = Slam(handheld_clip.intrinsics, SlamConfig())
    H, W = 240, 320
    ramp = np.tile(np.linspace(60, 200, W, dtype=np.float32), (H, 1))
    for i in range(8):
        img = np.full((H, W), 128, np.uint8) if i % 2 else ramp.astype(np.uint8)
        r = slam.track(img, i / 30.0)
        assert r.state == TrackingState.NOT_INITIALIZED
        assert r.n_tracked == 0 and np.all(np.isfinite(r.T_wc))
    assert len(slam.keyframes) == 0


def test_parallax_requirement_relaxes_after_the_configured_frames_and_restarts():
    from gr_jax.slam.frontend import Features
    from gr_jax.slam.initializer import Initializer
    cfg = SlamConfig(init_min_parallax_deg=3.0, init_fallback_parallax_deg=1.0,
                     init_relax_frames=5)
    rng = np.random.default_rng(0)
    X = np.stack([rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300), rng.uniform(3, 6, 300)],
                 1)
    desc = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    init = Initializer(K, cfg)
    seen = []
    for i in range(8):  # a camera turning on the spot: no parallax, nothing to reconstruct
        uv = _views(X, _motion(np.radians(1.0 * i), (0.0, 0.0, 0.0)))[1].astype(np.float32)
        f = Features(uv, np.zeros(300, np.int32), desc.copy())
        assert init.step(f, i, 0.1 * i, None) is None
        seen.append(init.min_parallax())
    assert seen[:4] == [3.0] * 4 and seen[5:] == [1.0] * 3
    init.restart()
    assert init.ref is None and init.min_parallax() == 3.0


def test_a_reference_left_by_the_view_is_replaced():
    """A camera turning on the spot while the reference's features leave the view (40 of 300
    a frame): below init_reset_followed_ratio of them followed, the current frame becomes the
    reference; at 0 (off) the reference stays (init_min_matches is 30 here)."""
    import dataclasses

    from gr_jax.slam.frontend import Features
    from gr_jax.slam.initializer import Initializer
    base = SlamConfig(init_min_matches=30, init_relax_frames=100)
    rng = np.random.default_rng(1)
    X = np.stack([rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300), rng.uniform(3, 6, 300)],
                 1)
    desc = rng.integers(0, 256, (300, 32), dtype=np.uint8)

    def run(**kw):
        init = Initializer(K, dataclasses.replace(base, **kw))
        refs, reasons = [], []
        for i in range(6):
            uv = _views(X, _motion(np.radians(1.0 * i), (0.0, 0.0, 0.0)))[1].astype(np.float32)
            keep = np.arange(300 - 40 * i)
            f = Features(uv[keep], np.zeros(keep.size, np.int32), desc[keep].copy())
            assert init.step(f, i, 0.1 * i, None) is None
            refs.append(init.ref_index)
            reasons.append(init.last_reason)
        return refs, reasons

    # followed: 260 / 220 / 180 / 140 / 100 of 300 at frames 1-5; the new reference at
    # frame 4 keeps 100 of its 140 at frame 5
    refs, reasons = run(init_reset_followed_ratio=0.0)
    assert refs == [0] * 6 and "new reference" not in " ".join(reasons)
    refs, reasons = run(init_reset_followed_ratio=0.5)
    assert refs == [0, 0, 0, 0, 4, 4]
    assert "140 of the reference's 300 features followed: a new reference" in reasons[4]
    assert run(init_reset_followed_ratio=0.25)[0] == [0] * 6  # 100 / 300 is not below 0.25
    with pytest.raises(ValueError, match="init_reset_followed_ratio"):
        SlamConfig(init_reset_followed_ratio=1.0)


def test_a_static_camera_keeps_its_reference_a_moving_one_takes_a_new_one():
    """Past init_max_frames a reference is replaced only if its features moved (a pan without
    parallax); a camera that has not moved waits on, so its frames can be posed later."""
    from gr_jax.slam.frontend import Features
    from gr_jax.slam.initializer import Initializer
    cfg = SlamConfig(init_max_frames=5)
    rng = np.random.default_rng(0)
    uv = rng.uniform([40, 40], [280, 200], (300, 2)).astype(np.float32)
    desc = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    for shift, kept in ((0.0, True), (1.0, False)):
        init = Initializer(K, cfg)
        for i in range(10):
            f = Features(uv + [shift * i, 0.0], np.zeros(300, np.int32), desc.copy())
            assert init.step(f, i, 0.1 * i, None) is None
        assert (init.ref_index == 0) == kept, shift
        assert (len(init.history) == 9) == kept


def test_frames_of_a_static_start_are_posed_once_the_camera_moves(handheld_clip, handheld_gray):
    """A camera that stands still for longer than init_max_frames, then moves: every frame
    of the wait is posed at the start pose (ORB-SLAM loses them all)."""
    from gr_jax.eval.trajectory import align_trajectory
    # 3 deg: the camera moves from frame 12 and this initialises at frame 18; at the default
    # 5 deg it initialises at frame 39 of these 51, too late for the 95 % asserted below
    wait, cfg = 12, SlamConfig(init_max_frames=8, init_min_parallax_deg=3.0)
    gray = np.concatenate([np.repeat(handheld_gray[:1], wait, 0), handheld_gray[1:40]])
    gt = np.concatenate([np.repeat(np.asarray(handheld_clip.gt_poses[:1]), wait, 0),
                         np.asarray(handheld_clip.gt_poses[1:40])]).astype(np.float64)
    slam = Slam(handheld_clip.intrinsics, cfg)
    for i, g in enumerate(gray):
        slam.track(g, 0.05 * (i + 1))
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    assert ok[:wait].all() and ok.mean() >= 0.95
    s, R, t = align_trajectory(T[ok], gt[ok], "sim3")
    start = s * R @ T[:wait, :3, 3].T + t[:, None]  # estimated start positions in gt's frame
    path = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum()
    assert np.abs(start - gt[0, :3, 3, None]).max() < 0.03 * path


def test_a_fallback_essential_is_taken_once_two_frames_agree():
    """E tried because H was ambiguous: taken only when consecutive frames give the same
    direction of travel (a planar view's twin flips it); other results are taken at once."""
    import dataclasses

    from gr_jax.slam import SlamConfig
    from gr_jax.slam.initializer import Initializer, TwoViewResult

    def result(t, fallback=True):
        T = np.eye(4)
        T[:3, 3] = t
        return TwoViewResult(T, np.zeros((0, 3)), np.zeros(0, bool), "E", fallback)

    cfg = dataclasses.replace(SlamConfig(), init_fallback_confirm_deg=20.0)
    init = Initializer(np.eye(3), cfg)
    init.restart()
    assert init.confirmed(result([0, 0, 1], fallback=False))
    assert not init.confirmed(result([0, 0, 1]))  # the first: nothing to agree with
    assert not init.confirmed(result([1, 0, 0.2]))  # flipped (the twin)
    assert init.confirmed(result([1, 0, 0.3]))  # 5 deg from the last one
    off = Initializer(np.eye(3), dataclasses.replace(cfg, init_fallback_confirm_deg=0.0))
    off.restart()
    assert off.confirmed(result([0, 0, 1]))


def test_rotation_only_fit_recovers_a_turn():
    from gr_jax.slam.initializer import rotation_only

    rng = np.random.default_rng(0)
    pts = rng.uniform([-2, -1.5, 2], [2, 1.5, 6], (200, 3))
    T = _motion(angle=0.04, t=(0, 0, 0))
    x1, x2 = _views(pts, T)
    np.testing.assert_allclose(rotation_only(x1, x2, K), T[:3, :3], atol=1e-9)


def test_a_homography_is_taken_once_two_frames_agree_on_its_motion():
    """With init_h_confirm_deg, H waits for the next frame's H: the same direction of travel,
    and a rotation step between the two that the frames' own matches show (a small
    baseline's wrong decomposition turns by degrees a frame where the camera turns by 0.2)."""
    import dataclasses

    from gr_jax.slam.initializer import Initializer, TwoViewResult

    rng = np.random.default_rng(1)
    pts = rng.uniform([-2, -1.5, 2], [2, 1.5, 6], (200, 3))

    def frame(init, angle):  # the reference's features seen after a pure turn by `angle`
        T = _motion(angle=angle, t=(0, 0, 0))
        init.last_uv = _views(pts, T)[1]
        init.alive = np.ones(len(pts), bool)

    def result(angle, t=(1.0, 0.0, 0.1), model="H"):
        T = _motion(angle=angle, t=t)
        return TwoViewResult(T, np.zeros((0, 3)), np.zeros(0, bool), model, False)

    cfg = dataclasses.replace(SlamConfig(), init_h_confirm_deg=5.0, init_confirm_rotation_deg=1.0)
    init = Initializer(K, cfg)
    init.restart()
    frame(init, 0.010)
    assert init.confirmed(result(0.010, model="E"))  # E (not a fallback): at once
    assert not init.confirmed(result(0.010))  # the first H: nothing to agree with
    frame(init, 0.0135)  # the camera turned 0.2 deg more
    assert init.confirmed(result(0.0135))  # and so did the reconstruction
    frame(init, 0.017)
    assert not init.confirmed(result(0.060))  # a 2.4 deg turn the matches do not show
    frame(init, 0.0205)
    assert not init.confirmed(result(0.0205, t=(0.0, 1.0, 0.1)))  # a swing in direction
    off = Initializer(K, dataclasses.replace(cfg, init_h_confirm_deg=0.0))
    off.restart()
    assert off.confirmed(result(0.01))


def test_without_the_e_fallback_an_ambiguous_homography_waits(monkeypatch):
    """A planar view whose homography poses are ambiguous (stood in for by _best_motion giving
    no H pose) is reconstructed from E only with init_e_fallback; else it is passed over."""
    import dataclasses

    from gr_jax.slam import initializer as ini

    rng = np.random.default_rng(1)
    X = np.stack([rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300), np.full(300, 4.0)], 1)
    x1, x2 = _views(X, _motion(), noise=0.5)
    tried = []

    def best_motion(candidates, K, x1, x2, inlier, cfg, ambiguity, why=None):
        tried.append(ambiguity == 0.7)  # E's threshold (the homography's is 0.75)
        if not tried[-1]:
            why.append("ambiguous")
            return None  # the homography's poses: ambiguous
        return ini.TwoViewResult(np.eye(4), np.zeros((len(x1), 3)), inlier.copy(), "")

    monkeypatch.setattr(ini, "_best_motion", best_motion)
    res = reconstruct(x1, x2, K, dataclasses.replace(SlamConfig(), init_e_fallback=True))
    assert tried == [False, True] and res.model == "E" and res.fallback
    tried.clear()
    why = []
    assert reconstruct(x1, x2, K, SlamConfig(), why) is None  # the default: ORB-SLAM's rule
    assert tried == [False]  # H only
    assert why == ["homography: ambiguous (a near-planar view; the essential matrix is not "
                   "tried, as in ORB-SLAM)"]


def test_init_carry_decides_whether_undetected_features_are_followed():
    """init_carry false: a reference feature whose flow target has no detection is lost
    instead of carried (measured worse on the MAV stand-ins, so on by default)."""
    import cv2

    from gr_jax.slam.frontend import Features
    from gr_jax.slam.initializer import Initializer

    rng = np.random.default_rng(2)
    g0 = cv2.GaussianBlur(rng.integers(0, 256, (240, 320)).astype(np.uint8), (0, 0), 1.5)
    g1 = np.roll(g0, 2, axis=1)  # the image moved 2 px right
    F = np.zeros((240, 320, 2), np.float32)
    F[..., 0] = 2.0
    uv = rng.uniform([40, 40], [280, 200], (150, 2)).astype(np.float32)
    desc = rng.integers(0, 256, (150, 32), dtype=np.uint8)
    for carry, followed in ((True, 150), (False, 0)):
        init = Initializer(K, SlamConfig(init_carry=carry, init_min_matches=10))
        init.reset(Features(uv, np.zeros(150, np.int32), desc), 0, 0.0)
        far = Features(np.array([[5.0, 5.0]], np.float32), np.zeros(1, np.int32), desc[:1])
        m = init.follow(far, (F, np.ones((240, 320), bool), (g0, g1)))
        assert (m >= 0).sum() == followed, carry
        if carry:
            np.testing.assert_allclose(init.last_uv[m >= 0], uv + [2.0, 0.0], atol=1e-4)
