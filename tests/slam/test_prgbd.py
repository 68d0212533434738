"""Pseudo-RGBD: the SLAM fed a depth map per frame (slam.mode prgbd), and the online loop that
feeds it the depth of the network being refined (gr_jax.slam.online)."""

import json

import numpy as np
import pytest
from ci_model import CI_MODEL_ARGS

from gr_jax.eval.trajectory import align_trajectory
from gr_jax.slam import Slam, SlamConfig, TrackingState
from gr_jax.slam.tracking import project


@pytest.fixture(scope="module")
def prgbd_run(handheld_clip, handheld_gray):
    """pRGBD over the 60-frame hand-held clip with its true depth."""
    slam = Slam(handheld_clip.intrinsics, SlamConfig(mode="prgbd"))
    results = [slam.track(handheld_gray[i], handheld_clip.timestamps[i],
                          np.asarray(handheld_clip[i].depth)) for i in range(len(handheld_gray))]
    return slam, results


def test_prgbd_starts_at_the_first_frame_and_tracks_in_the_depths_scale(handheld_clip,
                                                                        prgbd_run):
    slam, results = prgbd_run
    assert results[0].state == TrackingState.OK  # no two-view initialisation to wait for
    assert all(r.state == TrackingState.OK for r in results)
    assert slam.map_starts == [dict(frame=0, reference=0, points=results[0].n_tracked)]
    _, T, _ = slam.trajectory()
    gt = np.asarray(handheld_clip.gt_poses, np.float64)
    gt = np.linalg.inv(gt[0]) @ gt  # the map starts at the first camera
    # monocular maps are scaled to a median depth of 1; with true depth the map is in metres
    scale, _, _ = align_trajectory(T, gt, "sim3")
    assert abs(scale - 1.0) < 0.05, scale
    err = np.linalg.norm(T[:, :3, 3] - gt[:, :3, 3], axis=1)
    travelled = np.linalg.norm(gt[-1, :3, 3] - gt[0, :3, 3])
    assert err.max() < 0.02 + 0.05 * travelled, (err.max(), travelled)


def test_prgbd_keyframes_carry_depth_and_make_points_from_it(handheld_clip, handheld_gray,
                                                              prgbd_run):
    slam, _ = prgbd_run
    kfs = slam.keyframes
    assert len(kfs) >= 3
    for kf in kfs:
        assert kf.depth is not None and kf.depth.shape == kf.point_ids.shape
        assert np.all(kf.depth >= 0)
    # later keyframes made points of their own from depth, not only by triangulation
    first = slam.map.first_kf[: slam.map.size][slam.map.valid[: slam.map.size]]
    assert len(np.unique(first)) >= 3
    # a map started from one frame: its points lie on that frame's depth
    fresh = Slam(handheld_clip.intrinsics, SlamConfig(mode="prgbd"))
    fresh.track(handheld_gray[0], 0.0, np.asarray(handheld_clip[0].depth))
    kf = fresh.keyframes[0]
    f = np.flatnonzero(kf.point_ids >= 0)
    assert f.size >= fresh.cfg.init_min_triangulated
    uv, z = project(kf.T_wc, fresh.map.xyz[kf.point_ids[f]], fresh.K)
    np.testing.assert_allclose(z, kf.depth[f], rtol=1e-9)
    np.testing.assert_allclose(uv, kf.features.uv[f], atol=1e-6)


def test_keyframe_points_from_depth_lie_on_it_and_leave_flow_track_ends_alone(handheld_clip,
                                                                               handheld_gray):
    slam = Slam(handheld_clip.intrinsics, SlamConfig(mode="prgbd"))
    slam.track(handheld_gray[0], 0.0, np.asarray(handheld_clip[0].depth))
    gt = np.asarray(handheld_clip.gt_poses, np.float64)
    T = np.linalg.inv(gt[0]) @ gt[5]
    feats = slam.orb(handheld_gray[5])
    z = slam._feature_depth(feats, np.asarray(handheld_clip[5].depth))
    tied = np.zeros(len(feats), bool)
    tied[::7] = True  # some features already tied to the first keyframe's points
    ids = np.where(tied, np.flatnonzero(slam.map.valid[: slam.map.size])[0], -1)
    kf = slam.map.add_keyframe(5, 5 / 30, T, feats, ids, depth=z)
    skip = np.zeros(len(feats), bool)
    skip[1::5] = True  # ends of flow tracks: local mapping triangulates those
    want = np.flatnonzero((z > 0) & ~skip & (kf.point_ids < 0))
    held = kf.point_ids.copy()
    before = slam.map.size
    n = slam._points_from_depth(kf, skip)
    made = np.flatnonzero(kf.point_ids >= before)
    assert n == made.size > 50 and np.array_equal(made, want)
    untouched = np.setdiff1d(np.arange(len(feats)), want)
    np.testing.assert_array_equal(kf.point_ids[untouched], held[untouched])
    uv, depth = project(kf.T_wc, slam.map.xyz[kf.point_ids[made]], slam.K)
    np.testing.assert_allclose(depth, z[made], rtol=1e-9)
    np.testing.assert_allclose(uv, feats.uv[made], atol=1e-6)
    assert set(kf.point_ids[made]) <= set(slam.map.recent)  # on probation, as triangulated


def test_prgbd_without_valid_depth_stays_not_initialized(handheld_clip, handheld_gray):
    slam = Slam(handheld_clip.intrinsics, SlamConfig(mode="prgbd"))
    H, W = handheld_gray.shape[1:]
    bad = [np.full((H, W), np.nan), np.zeros((H, W)), np.full((H, W), 50.0)]  # beyond depth_max
    for i, d in enumerate(bad):
        r = slam.track(handheld_gray[i], float(i), d)
        assert r.state == TrackingState.NOT_INITIALIZED
        assert np.all(np.isfinite(r.T_wc))
    with pytest.raises(ValueError, match="depth: expected"):
        slam.track(handheld_gray[3], 3.0, np.ones((H // 2, W)))


def test_prgbd_settings_are_checked():
    with pytest.raises(ValueError, match="mode"):
        SlamConfig(mode="stereo")
    with pytest.raises(ValueError, match="depth_min"):
        SlamConfig(depth_min=5.0, depth_max=1.0)


def test_refine_sequence_hands_a_callable_the_live_network(handheld_clip):
    """frames(infer): infer predicts with the parameters of the moment, so each frame of the
    online loop gets the depth of the network as refined so far."""
    from ci_model import CI_OVERRIDES

    from gr_jax.config import load_config
    from gr_jax.models.depth_model import DepthModel
    from gr_jax.refine.inputs import network_image, oracle_frames
    from gr_jax.refine.run import refine_sequence

    cfg = load_config(overrides=[*CI_OVERRIDES, "refine.keyframe_steps=1",
                                 "refine.frame_steps=1"])
    model = DepthModel.load(cfg.model)
    clip, n = handheld_clip, 12
    probe = network_image(clip[0].rgb, model.input_size)[None]
    seen = []

    def frames(infer):
        for k, f in enumerate(oracle_frames(clip, model.input_size, cfg.oracle,
                                            cfg.refine.max_map_points)):
            if k == n:
                break
            seen.append(np.asarray(infer(probe))[0])
            yield f
        seen.append(np.asarray(infer(probe))[0])  # asked for after the last frame's steps

    out = refine_sequence(clip, model, cfg, frames, progress=False)
    assert len(out["index"]) == n and out["steps"][-1] > 0
    # before any step: the pretrained network; at the end: the refined one
    np.testing.assert_allclose(seen[0], np.asarray(model.network.apply(model.params, probe))[0],
                               rtol=1e-4, atol=1e-4)
    final = np.asarray(model.network.apply(out["params"], probe))[0]
    np.testing.assert_allclose(seen[-1], final, rtol=1e-4, atol=1e-4)
    assert np.abs(seen[-1] - seen[0]).max() > 1e-3


@pytest.mark.slow
def test_run_with_the_online_prgbd_slam(tmp_path):
    from gr_jax.cli import main

    out = tmp_path / "run"
    rc = main(["run", "synthetic:train/room_000", *CI_MODEL_ARGS, "--frames", "30", "--slam",
               "--set", "slam.mode=prgbd", "--out", str(out)])
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["mode"] == "slam" and m["config"]["slam"]["mode"] == "prgbd"
    assert m["trajectory"]["scale_alignment"] is None  # the map has the network's scale
    assert m["trajectory"]["tracked_frames"] >= 25
    s = json.loads((out / "slam" / "metrics.json").read_text())
    assert s["mode"] == "prgbd" and s["frames"] == 30
    rows = np.loadtxt(out / "slam" / "trajectory.txt")
    assert rows.shape[0] == s["trajectory"]["tracked_frames"]
    assert (out / "mesh.ply").stat().st_size > 0


def test_refine_points_setting_is_checked():
    assert SlamConfig().refine_points == "final"
    with pytest.raises(ValueError, match="refine_points"):
        SlamConfig(refine_points="all")
