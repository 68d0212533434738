"""Refinement inputs from files: lost frames kept, observation files, point visibility, and the
scale alignment of monocular trajectories (paper Eq. 1)."""

import numpy as np
import pytest

from gr_jax.data.sequence import InMemorySequence
from gr_jax.geometry.camera import Intrinsics
from gr_jax.outputs import write_tum_trajectory
from gr_jax.refine.inputs import (
    ScaleAlignment,
    read_observations,
    trajectory_frames,
    visible_points,
)

SIZE_HW = (24, 32)


def _sequence(n=6, W=64, H=48):
    t = 1.0 + np.arange(n) / 10.0
    rgb = np.random.default_rng(0).uniform(0, 1, (n, H, W, 3)).astype(np.float32)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = 0.1 * np.arange(n)
    return InMemorySequence("clip", Intrinsics.create(50.0, 50.0, 31.5, 23.5, W, H), t, rgb,
                            poses=poses)


def test_frames_without_a_pose_are_lost_not_dropped(tmp_path):
    seq = _sequence()
    T = seq.gt_poses.copy()
    T[2] = np.nan  # not written: no pose near frame 2
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, T)
    with pytest.warns(UserWarning, match="1 of 6 frames of clip have no pose"):
        frames = list(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt"))
    assert [f.index for f in frames] == list(range(6))
    assert [f.tracking_ok for f in frames] == [True, True, False, True, True, True]
    np.testing.assert_allclose(frames[3].T_wc, seq.gt_poses[3], atol=1e-6)


def test_trajectory_in_another_clock_is_an_error(tmp_path):
    seq = _sequence()
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps + 100.0, seq.gt_poses)
    with pytest.raises(ValueError, match="same clock"):
        next(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt"))
    # EuRoC stamps in nanoseconds, as ORB-SLAM3 writes them
    write_tum_trajectory(tmp_path / "ns.txt", (seq.timestamps + 1.4e9) * 1e9, seq.gt_poses)
    with pytest.raises(ValueError, match="nanoseconds.*1e9"):
        next(trajectory_frames(seq, SIZE_HW, tmp_path / "ns.txt"))


def test_observations_reach_their_frame_at_network_resolution(tmp_path):
    seq = _sequence()
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, seq.gt_poses)
    ts = seq.timestamps
    (tmp_path / "obs.txt").write_text(
        "# timestamp u v depth\n"
        f"{ts[1]:.6f} 31.5 23.5 2.0\n{ts[1]:.6f} 2 2 3.0\n{ts[4]:.6f} 60 44 1.5\n"
        f"{ts[4]:.6f} 0 0 1.5\n")  # the last one: its bilinear footprint leaves the image
    frames = list(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt",
                                    observations=tmp_path / "obs.txt"))
    assert [int(f.mp_mask.sum()) for f in frames] == [0, 2, 0, 0, 1, 0]
    uv = frames[1].mp_uv[frames[1].mp_mask]
    # Half resolution with the pixel-centre convention: u' = (u + 0.5) / 2 - 0.5.
    np.testing.assert_allclose(sorted(uv[:, 0]), [0.75, 15.5])
    np.testing.assert_allclose(sorted(frames[1].mp_depth[frames[1].mp_mask]), [2.0, 3.0])


def test_observations_in_another_clock_are_an_error(tmp_path):
    seq = _sequence()
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, seq.gt_poses)
    (tmp_path / "obs.txt").write_text(f"{seq.timestamps[1] + 100:.6f} 31.5 23.5 2.0\n")
    with pytest.raises(ValueError, match="observations .* same clock"):
        next(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt",
                               observations=tmp_path / "obs.txt"))


def test_points_from_a_ply_equal_the_same_points_from_npy(tmp_path):
    from gr_jax.slam.commands import _write_ply

    seq = _sequence()
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, seq.gt_poses)
    rng = np.random.default_rng(2)
    pts = np.concatenate([rng.uniform(-0.3, 0.3, (40, 2)), rng.uniform(1, 2, (40, 1))], 1)
    pts = np.round(pts, 5)  # the PLY writer's precision
    _write_ply(tmp_path / "p.ply", pts)
    np.save(tmp_path / "p.npy", pts)
    a = list(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt", points=tmp_path / "p.ply"))
    b = list(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt", points=tmp_path / "p.npy"))
    assert sum(int(f.mp_mask.sum()) for f in a) > 0
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.mp_mask, fb.mp_mask)
        np.testing.assert_allclose(fa.mp_depth, fb.mp_depth, atol=1e-6)
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nend_header\n")
    with pytest.raises(ValueError, match="ASCII PLY"):
        next(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt", points=tmp_path / "bad.ply"))


def test_bad_observation_line_names_the_line(tmp_path):
    (tmp_path / "obs.txt").write_text("1.0 2 3 4\n1.0 2 three 4\n")
    with pytest.raises(ValueError, match="line 2"):
        read_observations(tmp_path / "obs.txt")


def test_point_behind_a_nearer_one_is_hidden():
    uv = np.array([[5.0, 5.0], [5.5, 6.0], [20.0, 5.0]])
    z = np.array([1.0, 3.0, 3.0])  # the second sits behind the first, in the same cell
    np.testing.assert_array_equal(visible_points(uv, z, (32, 24)), [True, False, True])


def test_world_points_behind_a_wall_of_points_are_not_used(tmp_path):
    seq = _sequence(n=1)
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, seq.gt_poses)
    g = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 30), np.linspace(-0.4, 0.4, 30)), -1)
    wall = np.concatenate([g.reshape(-1, 2), np.full((900, 1), 1.0)], 1)
    behind = wall.copy()
    behind[:, 2] = 4.0
    behind[:, :2] *= 4.0  # same pixels, four times as far
    np.save(tmp_path / "p.npy", np.concatenate([wall, behind]))
    (f,) = trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt", points=tmp_path / "p.npy",
                             max_points=4096)
    d = f.mp_depth[f.mp_mask]
    assert len(d) > 50 and np.all(np.abs(d - 1.0) < 1e-4)


def _frames_with_points(tmp_path, scale):
    seq = _sequence()
    T = seq.gt_poses.copy()
    T[:, :3, 3] *= scale
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, T)
    rng = np.random.default_rng(1)
    lines = [f"{t:.6f} {rng.uniform(0, 63):.3f} {rng.uniform(0, 47):.3f} {2.0 * scale:.6f}"
             for t in seq.timestamps for _ in range(20)]
    (tmp_path / "obs.txt").write_text("\n".join(lines) + "\n")
    return trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt", observations=tmp_path / "obs.txt")


def test_scale_alignment_undoes_an_arbitrary_trajectory_scale(tmp_path):
    # The "network" predicts 2 m everywhere; the trajectory and its points are at 0.3x.
    align = ScaleAlignment(lambda images: np.full(images.shape[:3], 2.0, np.float32))
    frames = list(align.frames(_frames_with_points(tmp_path, 0.3)))
    assert align.scale == pytest.approx(1 / 0.3, rel=1e-5)
    assert len(frames) == 6
    for f in frames:
        np.testing.assert_allclose(f.mp_depth[f.mp_mask], 2.0, rtol=1e-5)
    np.testing.assert_allclose(frames[5].T_wc[0, 3], 0.5, rtol=1e-5)


def test_scale_alignment_without_points_says_what_to_do(tmp_path):
    seq = _sequence()
    write_tum_trajectory(tmp_path / "t.txt", seq.timestamps, seq.gt_poses)
    align = ScaleAlignment(lambda images: np.ones(images.shape[:3], np.float32))
    with pytest.raises(ValueError, match="--trajectory-scale metric"):
        list(align.frames(trajectory_frames(seq, SIZE_HW, tmp_path / "t.txt")))


def test_scale_alignment_ignores_a_far_point_of_no_parallax(tmp_path):
    """One point per frame at 300x the true depth (a SLAM point of near-zero parallax) would
    set the least-squares scale alone (weight d_map^2); the median-ratio inlier band drops it."""
    def frames():
        out = list(_frames_with_points(tmp_path, 0.3))
        for f in out:
            f.mp_depth[np.flatnonzero(f.mp_mask)[0]] *= 300.0
        return out

    net = lambda images: np.full(images.shape[:3], 2.0, np.float32)  # noqa: E731
    align = ScaleAlignment(net)
    list(align.frames(frames()))
    assert align.scale == pytest.approx(1 / 0.3, rel=1e-5)
    bare = ScaleAlignment(net, inlier_factor=np.inf)  # the bare Eq. 1: the far points win
    list(bare.frames(frames()))
    assert bare.scale < 0.1 * (1 / 0.3)
