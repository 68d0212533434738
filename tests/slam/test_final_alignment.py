"""End-of-run alignment of keyframe observations (gr_jax/slam/final_alignment.py)."""

import cv2
import numpy as np
import pytest
from skimage import data

from gr_jax.eval.map_points import triangulated_depth_errors
from gr_jax.slam import Slam, SlamConfig
from gr_jax.slam.final_alignment import align_observations, lk_align


def _shifted(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)


def test_lk_align_finds_a_subpixel_shift_and_rejects_flat_patches():
    img = cv2.resize(data.camera(), (320, 240), interpolation=cv2.INTER_AREA)
    img[:, :60] = 128  # a flat band: nothing to align on
    dx, dy = 0.37, -0.61
    moved = _shifted(img, dx, dy)
    corners = cv2.goodFeaturesToTrack(img[20:-20, 80:-20], 10, 0.05, 20).reshape(-1, 2) + [80, 20]
    ref = np.concatenate([corners, [[30.0, 120.0]]]).astype(np.float32)
    start = ref + np.array([dx + 1.2, dy - 0.9], np.float32)
    out, ok = lk_align(img, moved, ref, start, 11, 1, 0.3, 3.0)
    assert ok[:-1].sum() >= 8 and not ok[-1]
    # OpenCV's fixed-point LK, stopped at 0.01 px steps, on a bilinear resampling: a tenth of
    # a pixel at the median, a few tenths at worst (the 0.3 px forward-backward bound)
    err = np.linalg.norm(out[:-1][ok[:-1]] - (ref[:-1][ok[:-1]] + [dx, dy]), axis=1)
    assert np.median(err) < 0.1 and err.max() < 0.35, err
    np.testing.assert_array_equal(out[-1], start[-1])  # not aligned: left where it was


def test_lk_align_rejects_a_jump_past_max_shift():
    img = cv2.resize(data.camera(), (320, 240), interpolation=cv2.INTER_AREA)
    moved = _shifted(img, 2.5, 0.0)
    ref = cv2.goodFeaturesToTrack(img[20:-20, 20:-20], 10, 0.05, 20).reshape(-1, 2) + 20
    ref = ref.astype(np.float32)
    _, ok = lk_align(img, moved, ref, ref.copy(), 11, 1, 0.3, 1.0)
    assert not ok.any()  # each would move 2.5 px, more than 1
    out, ok = lk_align(img, moved, ref, ref.copy(), 11, 1, 0.3, 3.0)
    assert ok.sum() >= 8
    assert np.median(np.abs(out[ok, 0] - ref[ok, 0] - 2.5)) < 0.1


def _gt_triangulation_error(slam: Slam, clip) -> float:
    """Median relative depth error of the map points triangulated with the ground-truth poses
    from their keyframe observations (so the poses drop out and the pixels alone count)."""
    return float(np.nanmedian(triangulated_depth_errors(slam.map, clip)[1]))


@pytest.mark.slow
def test_aligned_observations_triangulate_nearer_the_true_depth(handheld_clip, handheld_gray):
    slam = Slam(handheld_clip.intrinsics, SlamConfig(final_alignment=False))
    for i in range(len(handheld_gray)):
        slam.track(handheld_gray[i], handheld_clip.timestamps[i])
    slam.finish()
    before = _gt_triangulation_error(slam, handheld_clip)
    images = {i: handheld_gray[i] for i in range(len(handheld_gray))}
    counts = align_observations(slam.map, images)
    after = _gt_triangulation_error(slam, handheld_clip)
    assert counts["aligned"] > 0.3 * counts["observations"] > 0
    assert after < 0.8 * before, (before, after)


def test_finish_aligns_and_adjusts_each_map_once(handheld_clip, handheld_gray):
    frames = range(30)
    runs = {}
    for on in (False, True):
        slam = Slam(handheld_clip.intrinsics, SlamConfig(final_alignment=on))
        for i in frames:
            slam.track(handheld_gray[i], handheld_clip.timestamps[i])
        uv = {k: kf.features.uv.copy() for k, kf in slam.map.keyframes.items()}
        slam.finish()
        runs[on] = (slam, uv)
    off, uv_off = runs[False]
    assert off.final_summary == []
    assert all(np.array_equal(kf.features.uv, uv_off[k]) for k, kf in off.map.keyframes.items())
    on, uv_on = runs[True]
    assert len(on.final_summary) == 1 and on.final_summary[0]["aligned"] > 0
    assert np.isfinite(on.final_summary[0]["ba_rmse_px"])  # the final BA ran
    moved = sum(int(np.any(kf.features.uv != uv_on[k], 1).sum())
                for k, kf in on.map.keyframes.items())
    assert 0 < moved <= on.final_summary[0]["aligned"]
    T = on.trajectory()[1].copy()
    on.finish()  # a second call leaves everything as it was
    np.testing.assert_array_equal(on.trajectory()[1], T)
    assert len(on.final_summary) == 1
    # every keyframe kept its image, the others in the window too
    assert {kf.frame_index for kf in on.map.keyframes.values()} <= set(on._images)
    assert np.isfinite(on.trajectory()[1]).all()


def _map_of_rays(offsets_px):
    """A map of two points seen by four keyframes translating along x, observations offset by
    offsets_px [2] px in u in every keyframe; returns (map, point ids, X [2, 3], centres)."""
    from gr_jax.slam.frontend import Features
    from gr_jax.slam.map import Map
    mp = Map()
    X = np.array([[0.0, 0.0, 2.0], [0.3, 0.1, 3.0]])
    centres = [np.array([x, 0.0, 0.0]) for x in (0.0, 0.05, 0.1, 0.2)]
    kfs = []
    for c in centres:
        T = np.eye(4)
        T[:3, 3] = c
        xc = X - c
        uv = xc[:, :2] / xc[:, 2:] * 250.0 + [160.0, 120.0]
        uv[:, 0] += offsets_px
        kfs.append(mp.add_keyframe(len(kfs), float(len(kfs)), T, Features(
            uv.astype(np.float32), np.zeros(2, np.int32), np.zeros((2, 32), np.uint8)),
            np.full(2, -1)))
    ids = mp.add_points(X, kfs[0], np.arange(2))
    for kf in kfs[1:]:
        for j, p in enumerate(ids):
            mp.add_observation(int(p), kf, j)
    return mp, np.asarray(ids), X, centres


def test_point_depth_error_is_the_two_view_disparity_error():
    from gr_jax.slam.final_alignment import point_depth_error
    K = np.array([[250.0, 0, 160], [0, 250, 120], [0, 0, 1]])
    mp, ids, X, c = _map_of_rays([0.5, 0.0])
    e = point_depth_error(mp, ids, K, 0.25)
    for j, sigma in enumerate((0.5, 0.25)):  # the second: no residual, so the floor
        a, b = X[j] - c[0], X[j] - c[-1]  # the widest pair of rays
        theta = np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
        np.testing.assert_allclose(e[j], np.sqrt(2) * sigma / (250 * theta), rtol=1e-6)
    # one observation left: no parallax to speak of
    for k in list(mp.obs[int(ids[0])])[1:]:
        mp.obs[int(ids[0])].pop(k)
    assert np.isinf(point_depth_error(mp, ids[:1], K, 0.25)[0])


def test_frame_points_keep_only_points_within_the_depth_error_bound(handheld_run):
    import dataclasses

    from gr_jax.slam.final_alignment import point_depth_error
    slam, _ = handheld_run
    cfg = slam.cfg
    try:
        slam.cfg = dataclasses.replace(cfg, refine_max_depth_error=0.0)
        loose = slam.final_frame_points()
        slam.cfg = dataclasses.replace(cfg, refine_max_depth_error=0.02)
        tight = slam.final_frame_points()
    finally:
        slam.cfg = cfg
    n_loose = sum(len(fp.point_ids) for _, fp in loose)
    n_tight = sum(len(fp.point_ids) for _, fp in tight)
    assert 0 < n_tight < n_loose
    ids = np.unique(np.concatenate([fp.point_ids for _, fp in tight]))
    assert np.all(point_depth_error(slam.map, ids, slam.K, cfg.refine_min_residual_px) <= 0.02)
    for (t0, a), (t1, b) in zip(loose, tight, strict=True):  # a subset, frame by frame
        assert t0 == t1 and set(b.point_ids.tolist()) <= set(a.point_ids.tolist())


def test_images_kept_for_a_reference_frame_through_a_static_start(handheld_clip,
                                                                  handheld_gray):
    """A camera that has not moved keeps its first frame as the initialiser's reference for
    as long as it stands: that frame's image stays (the first keyframe's, once it moves),
    while frames that can no longer become keyframes are let go."""
    slam = Slam(handheld_clip.intrinsics, SlamConfig(backfill_frames=0, init_max_frames=5))
    for i in range(70):
        slam.track(handheld_gray[0], 0.1 * i)
    assert slam.initializer.ref_index == 0
    assert 0 in slam._images and len(slam._images) < 40
    buf = handheld_gray[1].copy()
    slam.track(buf, 7.0)
    buf[:] = 0  # the caller reuses its buffer: the image kept is a copy
    assert slam._images[70].max() > 0
