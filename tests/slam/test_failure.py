"""Failure handling: black / saturated frames give LOST and tracking resumes by
relocalisation; bad input gives a one-line error, never a crash or a NaN pose."""

import dataclasses

import numpy as np
import pytest

from gr_jax.eval.trajectory import ate
from gr_jax.slam import Slam, SlamConfig, TrackingState


@pytest.fixture(scope="module")
def lost_run(handheld_clip, handheld_gray):
    """Frames 0-44 of the clip with frame 36 black and 40 saturated.

    Initialised at 3 deg of parallax (frame 7; the default 5 deg takes until frame 13) and
    with reinit_max_keyframes 2: the map (6 keyframes by frame 36 here, 5 at the default
    gate) is then past the size below which a loss drops it (ORB-SLAM's rule, default 5), so
    the losses are relocalised against it, which is what this fixture exercises."""
    slam = Slam(handheld_clip.intrinsics,
                SlamConfig(init_min_parallax_deg=3.0, reinit_max_keyframes=2))
    results = []
    for i in range(45):
        img = handheld_gray[i]
        if i == 36:
            img = np.zeros_like(img)
        elif i == 40:
            img = np.full_like(img, 255)
        results.append(slam.track(img, handheld_clip.timestamps[i]))
    return slam, results


def test_black_and_saturated_frames_are_lost_then_tracking_resumes(lost_run):
    slam, results = lost_run
    states = [r.state for r in results]
    assert states[35] == TrackingState.OK
    for bad in (36, 40):
        assert states[bad] == TrackingState.LOST
        assert results[bad].n_tracked == 0
        resumed = [i for i in range(bad + 1, bad + 4) if states[i] == TrackingState.OK]
        assert resumed, states[bad:bad + 4]
    assert all(np.all(np.isfinite(r.T_wc)) for r in results)
    _, T, st = slam.trajectory()
    assert np.all(np.isfinite(T)) and st[36] == TrackingState.LOST


def test_relocalised_pose_agrees_with_the_ground_truth(lost_run, handheld_clip):
    slam, results = lost_run
    _, T, st = slam.trajectory()
    gt = np.asarray(handheld_clip.gt_poses[:45], np.float64)
    # monocular scale from the frames before the loss (Sim3 alignment on frames 0-35)
    from gr_jax.eval.trajectory import align_trajectory
    ok = st[:36] == TrackingState.OK
    s, R, t = align_trajectory(T[:36][ok], gt[:36][ok], "sim3")
    after = [i for i in range(37, 45) if st[i] == TrackingState.OK]
    est = s * T[after, :3, 3] @ R.T + t
    err = np.linalg.norm(est - gt[after, :3, 3], axis=1)
    assert err.max() < 0.05, err


def test_bad_input_gives_one_line_errors(handheld_clip, handheld_gray):
    slam = Slam(handheld_clip.intrinsics, SlamConfig())
    slam.track(handheld_gray[0], 0.0)
    with pytest.raises(ValueError, match="timestamp"):
        slam.track(handheld_gray[1], 0.0)  # repeated
    with pytest.raises(ValueError, match="timestamp"):
        slam.track(handheld_gray[1], float("nan"))
    with pytest.raises(ValueError, match="expected 320x240"):
        slam.track(handheld_gray[1][:100], 0.1)
    r = slam.track(np.full((240, 320, 3), np.nan, np.float32), 0.2)  # NaN image: no features
    assert r.state == TrackingState.NOT_INITIALIZED and np.all(np.isfinite(r.T_wc))


def test_map_ids_mark_posed_frames(lost_run):
    slam, _ = lost_run
    _, _, st = slam.trajectory()
    ids = slam.map_ids()
    assert ids.shape == st.shape
    assert np.all((ids >= 0) == (st == TrackingState.OK))
    assert set(ids[ids >= 0]) == {0}  # relocalised into the same map


def test_a_new_map_starts_after_reinit_after_lost_frames(handheld_clip, handheld_gray):
    """Eight black frames with reinit_after_lost = 5: LOST for four frames, the fifth starts
    a new map (NOT_INITIALIZED); the frames after the dark spell initialise it as map 1, and
    the first map's frames keep their poses and map id 0 (reinit_max_keyframes = 0: the
    30-frame map is not dropped as too small; align_maps = 0: the new map is not placed in
    the first one's frame; bridge_max_frames = 0: nor by motion, test_bridge.py)."""
    cfg = SlamConfig(reinit_after_lost=5, reinit_max_keyframes=0, align_maps=0,
                     bridge_max_frames=0)
    slam = Slam(handheld_clip.intrinsics, cfg)
    states = []
    for i in range(60):
        img = np.zeros_like(handheld_gray[i]) if 30 <= i < 38 else handheld_gray[i]
        states.append(slam.track(img, handheld_clip.timestamps[i]).state)
    assert states[29] == TrackingState.OK
    assert states[30:34] == [TrackingState.LOST] * 4
    assert states[34:38] == [TrackingState.NOT_INITIALIZED] * 4
    ids = slam.map_ids()
    assert set(ids[:30]) == {0}
    assert TrackingState.OK in states[38:] and set(ids[38:][ids[38:] >= 0]) == {1}
    _, T, _ = slam.trajectory()
    assert np.all(np.isfinite(T))


def test_a_new_map_is_aligned_to_the_earlier_one(handheld_clip, handheld_gray):
    """The dark spell above with map alignment on (the default): once a keyframe of the new
    map relocalises in the first map, the new map is moved into its frame and scale, so its
    frames report map id 0 and one Sim3 aligns the whole trajectory to ground truth. Without
    alignment that single Sim3 cannot fit both maps (0.25 m here), with it 0.01 m; the bound
    sits between the two, well above the aligned figure."""
    cfg = SlamConfig(reinit_after_lost=5, reinit_max_keyframes=0,
                     bridge_max_frames=0)  # relocalisation alone, not the motion bridge
    slam = Slam(handheld_clip.intrinsics, cfg)
    for i in range(60):
        img = np.zeros_like(handheld_gray[i]) if 30 <= i < 38 else handheld_gray[i]
        slam.track(img, handheld_clip.timestamps[i])
    assert len(slam.alignments) == 1 and slam.alignments[0]["to_map"] == 0
    assert slam.alignments[0]["frame"] >= 38
    ids = slam.map_ids()
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    assert set(ids[ok]) == {0} and ok[38:].any()
    assert np.all(np.isfinite(T))
    gt = np.asarray(handheld_clip.gt_poses)
    assert ate(T[ok], gt[ok])["rmse"] < 0.05
    # the aligned map, dropped as too small on a loss, takes its frames and its alignment
    # with it: they turn LOST and the entry says so; the first map's frames stay as they were
    (al,) = slam.alignments
    assert al["dropped"] is False
    slam.cfg = dataclasses.replace(cfg, reinit_max_keyframes=10**6)
    slam._reset_map()
    assert al["dropped"] is True
    _, T2, st2 = slam.trajectory()
    assert not (st2[38:] == TrackingState.OK).any()
    np.testing.assert_array_equal(st2[:30], st[:30])
    np.testing.assert_array_equal(T2[:30], T[:30])
    slam._reset_map()  # the next map, empty and never aligned, marks nothing
    assert slam.alignments == [al]


def test_alignment_rescales_the_points_returned_before_it(handheld_clip, handheld_gray):
    """Frames tracked in the new map before it was aligned returned depths in its own scale:
    late_frame_points() hands them over again, times the alignment's scale, so observations
    agree with the moved poses (the returned uv and point ids are unchanged).
    refine_min_keyframes 2: a young map's points are handed out at all."""
    cfg = SlamConfig(reinit_after_lost=5, reinit_max_keyframes=0, refine_min_keyframes=2,
                     bridge_max_frames=0)  # the relocalisation's alignment alone
    slam = Slam(handheld_clip.intrinsics, cfg)
    returned = {}
    for i in range(60):
        img = np.zeros_like(handheld_gray[i]) if 30 <= i < 38 else handheld_gray[i]
        r = slam.track(img, handheld_clip.timestamps[i])
        returned[i] = r.frame_points
    (al,) = slam.alignments
    late = {round(t, 6): fp for t, fp in slam.late_frame_points()}
    ids = slam.map_ids()
    moved = [i for i in range(38, al["frame"]) if ids[i] == 0 and len(returned[i].depth)]
    assert moved
    for i in moved:
        fp = late[round(float(handheld_clip.timestamps[i]), 6)]
        np.testing.assert_array_equal(fp.point_ids, returned[i].point_ids)
        np.testing.assert_allclose(fp.depth, returned[i].depth * al["scale"], rtol=1e-6)


def test_a_frame_tracking_fewer_than_lost_min_tracked_is_lost(handheld_clip, handheld_gray):
    """Two runs are the same frame for frame until one of them loses track (no threads): with
    lost_min_tracked one above the inliers of a frame the default run tracked, that frame is
    lost in the second run; its pose optimisation still had enough for min_tracked
    (reinit_max_keyframes = 0: the young map is kept, so the state is LOST, not a new map).
    lost_min_ratio gates it by the reference keyframe's points; plain matching ignores both."""
    def run(cfg, n):
        slam = Slam(handheld_clip.intrinsics, cfg)
        return [slam.track(handheld_gray[i], handheld_clip.timestamps[i]) for i in range(n)]

    base = run(SlamConfig(reinit_max_keyframes=0), 25)
    ok = [i for i, r in enumerate(base) if r.state == TrackingState.OK]
    assert len(ok) >= 2, [r.state for r in base]
    k = ok[1]  # the first frame tracked after the one that initialised the map
    n_k = base[k].n_tracked
    assert n_k >= SlamConfig().lost_min_tracked
    strict = run(SlamConfig(reinit_max_keyframes=0, lost_min_tracked=n_k + 1,
                            lost_min_ratio=0.0), k + 1)
    assert [r.state for r in strict[:k]] == [r.state for r in base[:k]]
    assert strict[k].state == TrackingState.LOST and n_k + 1 > SlamConfig().min_tracked
    # with the ratio gate, only a fall against the reference keyframe's points loses track:
    # n_k is far above a millionth of them, and below 1.5x of them (the young map's points
    # are all the initial keyframe's, and frame k cannot tie more than the map holds)
    kept = run(SlamConfig(reinit_max_keyframes=0, lost_min_tracked=n_k + 1,
                          lost_min_ratio=1e-6), k + 1)
    assert kept[k].state == TrackingState.OK
    fell = run(SlamConfig(reinit_max_keyframes=0, lost_min_tracked=n_k + 1,
                          lost_min_ratio=1.5), k + 1)
    assert fell[k].state == TrackingState.LOST
    with pytest.raises(ValueError, match="lost_min_ratio"):
        SlamConfig(lost_min_ratio=-0.1)
    # plain matching loses track below min_tracked only
    plain = run(SlamConfig(flow_prior=False, reinit_max_keyframes=0,
                           lost_min_tracked=10 ** 6), 60)
    tracked = [r for r in plain if r.state == TrackingState.OK]
    assert len(tracked) >= 2 and min(r.n_tracked for r in tracked[1:]) >= 30
