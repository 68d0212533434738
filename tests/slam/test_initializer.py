"""Two-frame initialisation: model scores and selection, reconstruction, the Slam state."""

import numpy as np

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
    res = reconstruct(x1, x2, K, SlamConfig())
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
    uv = rng.uniform([0, 0], [320, 240], (300, 2)).astype(np.float32)
    desc = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    init = Initializer(K, cfg)
    seen = []
    for i in range(8):  # a static camera: every frame the same, nothing to reconstruct
        f = Features(uv.copy(), np.zeros(300, np.int32), desc.copy())
        assert init.step(f, i, 0.1 * i, None) is None
        seen.append(init.min_parallax())
    assert seen[:4] == [3.0] * 4 and seen[5:] == [1.0] * 3
    init.restart()
    assert init.ref is None and init.min_parallax() == 3.0
