"""The whole monocular system on a rendered clip: initialisation, keyframes, accuracy."""

import dataclasses

import numpy as np
import pytest

from gr_jax.eval.trajectory import align_trajectory, ate
from gr_jax.slam import SlamConfig, TrackingState
from gr_jax.slam.tracking import project


def _check_run(clip, slam, results, min_tracked_after_init, max_ate_fraction, init_within=30):
    states = [r.state for r in results]
    assert states[0] == TrackingState.NOT_INITIALIZED
    assert TrackingState.OK in states[:init_within]  # initialised within the first frames
    t, T, st = slam.trajectory()
    assert np.array_equal(t, clip.timestamps[: len(results)])
    assert np.all(np.isfinite(T)) and all(np.all(np.isfinite(r.T_wc)) for r in results)
    ok = st == TrackingState.OK
    first = states.index(TrackingState.OK)  # the frame that completed initialisation
    assert ok[first:].mean() >= min_tracked_after_init
    # the frames before: the reference (keyframe 0) and the frames waited through since it are
    # posed after the fact, from the reference features they followed; none of them was OK
    # live. Frames before a reference the initializer gave up on stay unposed (which
    # reference succeeds differs between CPUs: monocular runs are chaotic in the last bit)
    ref = int(np.argmax(ok))
    assert ok[ref] and ref < first and ok[ref:first].mean() >= min_tracked_after_init
    assert np.array_equal(st[:ref], np.full(ref, TrackingState.NOT_INITIALIZED))
    start = slam.map_starts[0]  # the run's log of map starts agrees
    assert (start["frame"], start["reference"]) == (first, ref)
    assert start["points"] >= slam.cfg.init_min_triangulated
    assert len(slam.keyframes) > 2 and len(slam.map_points) > 500
    gt = np.asarray(clip.gt_poses[: len(results)], np.float64)
    e = ate(T[ok], gt[ok], "sim3")
    path = np.linalg.norm(np.diff(gt[ok, :3, 3], axis=0), axis=1).sum()
    assert e["rmse"] < max_ate_fraction * path, (e, path)


def test_flow_prior_system_on_a_handheld_clip(handheld_clip, handheld_run):
    slam, results = handheld_run
    _check_run(handheld_clip, slam, results, 0.95, 0.03)


def test_frame_points_are_the_frames_own_filtered_observations(handheld_run):
    slam, results = handheld_run
    cfg = slam.cfg
    seen = 0
    for r in results:
        fp = r.frame_points
        if r.state != TrackingState.OK or fp.point_ids.size == 0:
            continue
        seen += 1
        n_kf = np.array([len(slam.map.obs[p]) for p in fp.point_ids])
        assert np.all(n_kf >= cfg.refine_min_keyframes)
        assert np.all(fp.depth > 0) and fp.uv.shape == (fp.point_ids.size, 2)
        assert fp.point_ids.size <= r.n_tracked
    assert seen > 10


def test_final_frame_points_filter_each_frames_observations_against_the_final_map(
        handheld_clip, handheld_run):
    """slam.refine_points final: every frame tracked in the end gets the points it observed,
    filtered with the keyframe counts, positions and poses after the last BA, so the frames
    tracked before any point was in 5 keyframes get points too."""
    slam, results = handheld_run
    cfg = slam.cfg
    t, T, states = slam.trajectory()
    final = dict(slam.final_frame_points())
    tracked = {float(x) for x, st in zip(t, states, strict=True) if st == TrackingState.OK}
    assert set(final) <= tracked and len(final) >= 0.9 * len(tracked)
    early = [float(handheld_clip.timestamps[i]) for i, r in enumerate(results)
             if r.frame_points.point_ids.size == 0 and float(handheld_clip.timestamps[i]) in final]
    assert early and all(final[x].point_ids.size > 0 for x in early[-3:])
    # a point a frame held when tracked and still holds in the end: the same pixel
    both = 0
    for i, r in enumerate(results):
        x = float(handheld_clip.timestamps[i])
        if x not in final or r.frame_points.point_ids.size == 0:
            continue
        now = dict(zip(final[x].point_ids.tolist(), final[x].uv, strict=True))
        for p, uv in zip(r.frame_points.point_ids.tolist(), r.frame_points.uv, strict=True):
            if p in now:
                both += 1
                np.testing.assert_array_equal(now[p], uv)
    assert both > 1000
    pose = dict(zip(t.tolist(), T, strict=True))
    for x, fp in final.items():
        assert np.all(slam.map.valid[fp.point_ids])
        n_kf = np.array([len(slam.map.obs[p]) for p in fp.point_ids])
        assert np.all(n_kf >= cfg.refine_min_keyframes)
        uv, z = project(pose[x], slam.map.xyz[fp.point_ids], slam.K)
        # trajectory() re-orthonormalises rotations the float32 solvers left ~1e-4 off SO(3)
        assert np.all(np.linalg.norm(uv - fp.uv, axis=1) < cfg.refine_max_error_px + 0.05)
        np.testing.assert_allclose(fp.depth, z, rtol=1e-3)


def test_frame_points_deeper_than_the_bound_are_left_out(handheld_run):
    """slam.refine_max_depth_ratio drops points deeper than that multiple of the frame's median
    (near-zero-parallax points drift far in BA); 0 keeps them all."""
    slam, _ = handheld_run
    cfg, frame = slam.cfg, slam._last
    try:
        slam.cfg = dataclasses.replace(cfg, refine_max_depth_ratio=0.0)
        every = slam._frame_points(frame)
        slam.cfg = dataclasses.replace(cfg, refine_max_depth_ratio=1.2)
        near = slam._frame_points(frame)
    finally:
        slam.cfg = cfg
    bound = 1.2 * np.median(every.depth)
    assert every.depth.size > 50 and np.any(every.depth > bound)
    assert set(near.point_ids) == set(every.point_ids[every.depth <= bound])


def test_motion_prior_system_on_a_handheld_clip(handheld_clip, handheld_gray, run_slam,
                                                monkeypatch):
    """slam.motion_prior > 0 (constant-velocity centre prior in every pose optimisation)
    tracks the clip as accurately; its information follows the map's scale."""
    from gr_jax.slam.tracking import PoseOptimizer
    seen = []
    call = PoseOptimizer.__call__

    def spy(self, *args, prior=None, **kw):
        seen.append(prior)
        return call(self, *args, prior=prior, **kw)

    monkeypatch.setattr(PoseOptimizer, "__call__", spy)
    slam, results = run_slam(handheld_clip, handheld_gray, SlamConfig(motion_prior=20.0))
    _check_run(handheld_clip, slam, results, 0.95, 0.03)
    with_prior = [p for p in seen if p is not None]
    assert len(with_prior) > len(seen) // 2  # it reaches the pose optimisations
    assert all(np.all(np.isfinite(c)) and np.ndim(info) == 0 and info > 0
               for c, info in with_prior)
    c, info = slam._motion_prior(slam._last, slam._last.T_wc)
    slam.map.xyz[: slam.map.size] *= 2.0  # twice the depths: a quarter of the information
    slam._last.T_wc[:3, 3] *= 2.0
    _, info2 = slam._motion_prior(slam._last, slam._last.T_wc)
    np.testing.assert_allclose(info2, info / 4.0, rtol=1e-9)
    # gated: none below a tiny gate; a huge gate gives the same prior in every direction
    slam.cfg = dataclasses.replace(slam.cfg, motion_prior_gate=1e-9)
    assert slam._motion_prior(slam._last, slam._last.T_wc) is None
    slam.cfg = dataclasses.replace(slam.cfg, motion_prior_gate=1e9)
    _, info3 = slam._motion_prior(slam._last, slam._last.T_wc)
    np.testing.assert_allclose(info3, info2 * np.eye(3), rtol=1e-6, atol=1e-6 * info2)
    for key in ("motion_prior", "motion_prior_gate"):
        for bad in (-1.0, float("nan")):
            with pytest.raises(ValueError, match=key):
                SlamConfig(**{key: bad})


def test_backfill_poses_the_frames_before_the_reference(handheld_clip, handheld_gray,
                                                        run_slam):
    """References given up every 5 frames leave frames before the one that initialises;
    backfill tracks them backwards against the new map, mapping as it goes: all posed, as
    accurate as the rest."""
    cfg = SlamConfig(init_max_frames=5, backfill_frames=100, backfill_after_keyframes=0)
    slam, results = run_slam(handheld_clip, handheld_gray, cfg)
    first = [r.state for r in results].index(TrackingState.OK)
    ref = slam.initializer.ref_index
    assert 5 < ref < first  # earlier references were given up: frames before ref are old ones
    assert all(r.state == TrackingState.NOT_INITIALIZED for r in results[:first])
    t, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    assert ok[:ref].all() and ok.mean() >= 0.95
    # going back, the keyframe rule made keyframes of earlier frames (the map grew backwards)
    assert any(kf.frame_index < ref for kf in slam.keyframes)
    gt = np.asarray(handheld_clip.gt_poses[: len(results)], np.float64)
    e = ate(T[ok], gt[ok], "sim3")
    path = np.linalg.norm(np.diff(gt[ok, :3, 3], axis=0), axis=1).sum()
    assert e["rmse"] < 0.03 * path, (e, path)
    # the backfilled frames' own error after the alignment of the whole run
    s, R, t0 = align_trajectory(T[ok], gt[ok], "sim3")
    err = np.linalg.norm(s * T[:ref, :3, 3] @ R.T + t0 - gt[:ref, :3, 3], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03 * path, (err, path)
    with pytest.raises(ValueError, match="backfill_frames"):
        SlamConfig(backfill_frames=-1)


def test_deferred_backfill_waits_for_the_map_then_for_the_end(handheld_clip, handheld_gray,
                                                               run_slam):
    """backfill_after_keyframes: the frames before the reference are posed only once the map
    has that many keyframes (the keyframes made going back come after them), or at finish()
    when it never gets there."""
    k = 4
    slam, results = run_slam(handheld_clip, handheld_gray,
                             SlamConfig(init_max_frames=5, backfill_frames=100,
                                        backfill_after_keyframes=k))
    ref = slam.initializer.ref_index
    assert ref > 5
    ok = slam.trajectory()[2] == TrackingState.OK
    assert ok[:ref].all()  # posed during the run, not by finish()
    back = [kf.id for kf in slam.keyframes if kf.frame_index < ref]
    assert back and min(back) == k  # made right after the forward map's k-th keyframe
    slam.finish()
    # what the backfilled frames observe, for refinement (they came before any TrackResult
    # had points)
    late = slam.late_frame_points()
    stamps = [t for t, _ in late]
    assert len(late) == ref and stamps == sorted(stamps)
    assert stamps[-1] < handheld_clip.timestamps[ref]
    assert sum(len(fp.depth) for _, fp in late) > 0
    assert all(np.all(fp.depth > 0) for _, fp in late)
    # a count never reached: unposed until the end of the stream says so
    slam, _ = run_slam(handheld_clip, handheld_gray,
                       SlamConfig(init_max_frames=5, backfill_frames=100,
                                  backfill_after_keyframes=10_000))
    ref = slam.initializer.ref_index
    assert not (slam.trajectory()[2][:ref] == TrackingState.OK).any()
    slam.finish()
    assert (slam.trajectory()[2][:ref] == TrackingState.OK).all()
    slam.finish()  # nothing left to do: a no-op
    with pytest.raises(ValueError, match="backfill_after_keyframes"):
        SlamConfig(backfill_after_keyframes=-1)


@pytest.mark.slow
def test_plain_matching_system_on_a_handheld_clip(handheld_clip, handheld_gray, run_slam):
    slam, results = run_slam(handheld_clip, handheld_gray, SlamConfig(flow_prior=False))
    # plain matching loses the reference's features before they reach the parallax gate (3 or
    # 5 deg alike) and initialises once the gate relaxes after init_relax_frames (30): frame 31
    _check_run(handheld_clip, slam, results, 0.9, 0.03,
               init_within=SlamConfig().init_relax_frames + 10)


def test_results_emit_refine_frames(handheld_clip, handheld_run, tmp_path):
    from gr_jax.outputs import write_tum_trajectory
    from gr_jax.refine.inputs import RefineFrame
    from gr_jax.slam.outputs import refine_frame
    slam, results = handheld_run
    i = len(results) - 1
    r = results[i]
    f = refine_frame(r, i, handheld_clip.timestamps[i], handheld_clip[i].rgb,
                     handheld_clip.intrinsics, (96, 128), max_points=64)
    assert isinstance(f, RefineFrame) and f.tracking_ok
    assert f.image.shape == (96, 128, 3) and f.mp_uv.shape == (64, 2)
    n = min(int(f.mp_mask.sum()), r.frame_points.uv.shape[0])
    assert n > 0
    assert np.all(f.mp_uv[f.mp_mask] >= -0.5) and np.all(f.mp_uv[f.mp_mask][:, 0] < 128)
    t, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    n = write_tum_trajectory(tmp_path / "t.txt", t, np.where(ok[:, None, None], T, np.nan))
    rows = np.loadtxt(tmp_path / "t.txt")
    assert n == int(ok.sum()) == len(rows) and rows.shape[1] == 8


@pytest.mark.slow
def test_runs_are_deterministic(handheld_clip, handheld_gray, run_slam):
    """Threads off (tracking and mapping in one thread): the same input, the same output."""
    clip = handheld_gray[:30]
    (a, _), (b, _) = (run_slam(handheld_clip, clip, SlamConfig()) for _ in range(2))
    ta, Ta, sa = a.trajectory()
    tb, Tb, sb = b.trajectory()
    assert np.array_equal(sa, sb)
    np.testing.assert_allclose(Ta, Tb, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.map_points, b.map_points, rtol=0, atol=1e-9)


def test_local_mapping_on_its_own_thread(handheld_clip, handheld_gray, run_slam):
    """threads: true runs local mapping beside tracking (no keyframe while it is busy). The
    run depends on timing, so only its invariants and a loose accuracy bound are checked."""
    slam, results = run_slam(handheld_clip, handheld_gray, SlamConfig(threads=True))
    _check_run(handheld_clip, slam, results, 0.8, 0.1)
    assert slam._worker is not None and slam._worker.idle()  # trajectory() waited for it
    assert len(slam.mapper.stats) >= len(slam.keyframes) - 2  # every keyframe was processed
    _check_observations(slam.map)


def _check_observations(mp):
    """Keyframe point ids and the map's observation lists say the same (local BA reads the
    former, the map's bookkeeping the latter)."""
    from_kf = {(int(p), k) for k, kf in mp.keyframes.items()
               for p in kf.point_ids[kf.point_ids >= 0]}
    from_obs = {(p, k) for p in range(mp.size) for k in mp.obs[p]}
    assert from_kf == from_obs and all(mp.valid[p] for p, _ in from_obs)


def test_keyframe_point_ids_agree_with_the_observations(handheld_run):
    _check_observations(handheld_run[0].map)


def test_late_observations_replace_a_frames_earlier_ones_in_time_order():
    """observations.txt: frames posed late (backfill) slot in by time; a frame that had points
    from a map since dropped keeps only its late ones (another map, another scale)."""
    from gr_jax.slam.commands import merge_observations, observation_lines
    from gr_jax.slam.system import FramePoints

    def fp(n, d):
        return FramePoints(np.arange(n), np.full((n, 2), 5.0, np.float32),
                           np.full(n, d, np.float32))

    lines = observation_lines(1.0, fp(2, 1.0)) + observation_lines(3.0, fp(1, 1.0))
    out = merge_observations(lines, [(0.5, fp(1, 2.0)), (1.0, fp(3, 4.0))])
    stamps = [float(line.split()[0]) for line in out]
    assert stamps == [0.5, 1.0, 1.0, 1.0, 3.0]
    assert [float(line.split()[3]) for line in out if line.startswith("1.000000")] == [4.0] * 3
    assert merge_observations(lines, []) == lines
