"""`gr-jax run` / `gr-jax refine` end to end on a tiny clip in the TUM and EuRoC layouts: oracle
and trajectory mode, with and without ground truth, every output file checked by content."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from ci_model import CI_OVERRIDES
from e2e_contract import (
    check_depth_pngs,
    check_metrics,
    check_report,
    check_written_last,
    metrics,
    read_tum_lines,
)
from e2e_inputs import DROPPED, SCALE, N
from scipy.spatial import cKDTree

from gr_jax.config import load_config, to_dict
from gr_jax.eval.trajectory import ate
from gr_jax.geometry.poses_np import invert_poses

# Poses pass through float32 (refinement's inputs) and 9 decimals (trajectory.txt): translations
# of a few metres (x SCALE) keep ~1e-6 m; rotations 1e-7.
POSE_ATOL = 1e-5


def gt_depth(clip, index) -> np.ndarray:
    return np.stack([clip[int(i)].depth for i in index])


def world_points(clip, stride: int = 2) -> np.ndarray:
    """Ground-truth surface points seen by the clip (every stride-th pixel of every frame)."""
    K = np.asarray(clip.intrinsics.K, np.float64)
    pts = []
    for i in range(len(clip)):
        f = clip[i]
        d = f.depth[::stride, ::stride].astype(np.float64)
        v, u = np.mgrid[0:f.depth.shape[0]:stride, 0:f.depth.shape[1]:stride]
        ok = np.isfinite(d) & (d > 0)
        xc = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)[ok]
        pts.append(xc @ f.T_wc[:3, :3].T + f.T_wc[:3, 3])
    return np.concatenate(pts)


def rpe_trans(est: np.ndarray, gt: np.ndarray, ids: np.ndarray, scale: float,
              across_gaps: bool) -> float:
    """Translation RPE over consecutive frames (only pairs whose frame ids differ by 1, unless
    across_gaps: then neighbours in the list, as if the frames were consecutive)."""
    i = np.arange(len(ids) - 1)
    if not across_gaps:
        i = i[np.diff(ids) == 1]
    e = est.copy()
    e[:, :3, 3] *= scale
    rel_e = invert_poses(e[i]) @ e[i + 1]
    rel_g = invert_poses(gt[i]) @ gt[i + 1]
    err = invert_poses(rel_g) @ rel_e
    return float(np.sqrt(np.mean(np.sum(err[:, :3, 3] ** 2, axis=1))))


def test_run_oracle_tum_writes_the_whole_contract(run_cli, tum_dir, clip):
    r = run_cli("run", tum_dir)
    assert r.code == 0, r.stderr
    m = metrics(r.out)
    check_metrics(m, mode="oracle", frames=N, depth=True)
    assert m["sequence"] == tum_dir.name
    assert m["config"] == to_dict(load_config(overrides=CI_OVERRIDES))
    # The oracle's poses are ground truth: no trajectory error against itself, nothing lost.
    traj = m["trajectory"]
    assert traj["source"] == "ground truth" and traj["align"] == "se3"
    assert traj["tracked_frames"] == N and traj["lost_frames"] == 0
    assert all(traj[k] is None for k in ("ate_rmse", "rpe_trans", "rpe_rot_deg", "scale",
                                         "scale_alignment"))
    # Refinement with exact poses and map points must beat the pretrained network.
    assert m["depth"]["refined"]["abs_rel"] < m["depth"]["pretrained"]["abs_rel"]
    assert m["mesh"] is None  # a TUM folder has no ground-truth mesh

    t, T = read_tum_lines(r.out / "trajectory.txt")
    np.testing.assert_allclose(t, clip.timestamps, atol=1e-6)
    np.testing.assert_allclose(T, clip.gt_poses, atol=POSE_ATOL)
    check_depth_pngs(r.out, t, gt_depth(clip, range(N)), m)

    mesh = trimesh.load(r.out / "mesh.ply")
    assert len(mesh.vertices) > 100 and len(mesh.faces) > 100
    # The mesh is the room the clip saw: its vertices lie on the ground-truth surface up to the
    # refined depth's error (median distance within 2 x its MAE plus the truncation band); a
    # mesh fused with wrong poses or units is metres off.
    dist, _ = cKDTree(world_points(clip)).query(np.asarray(mesh.vertices))
    band = m["config"]["tsdf"]["voxel_size"] * m["config"]["tsdf"]["truncation_voxels"]
    assert np.median(dist) < 2 * m["depth"]["refined"]["mae"] + band, np.median(dist)

    text = check_report(r.out, m)
    assert "Mesh: no ground-truth mesh" in text
    check_written_last(r.out)
    assert json.loads(r.stdout.strip().splitlines()[-1])["out"] == str(r.out)


def test_refine_oracle_euroc_has_no_mesh(run_cli, euroc_dir, clip):
    r = run_cli("refine", euroc_dir)
    assert r.code == 0, r.stderr
    m = metrics(r.out)
    check_metrics(m, mode="oracle", frames=N, depth=True)
    assert m["mesh"] is None and not (r.out / "mesh.ply").exists()
    assert m["trajectory"]["source"] == "ground truth"
    t, T = read_tum_lines(r.out / "trajectory.txt")
    np.testing.assert_allclose(t, clip.timestamps, atol=1e-6)  # EuRoC ns -> s
    np.testing.assert_allclose(T, clip.gt_poses, atol=POSE_ATOL)  # T_WB . T_BS round trip
    # EuRoC depth is the exported point cloud projected with a z-buffer, not the render.
    cloud_depth = np.stack([f.depth for f in (_euroc(euroc_dir)[i] for i in range(N))])
    check_depth_pngs(r.out, t, cloud_depth, m)
    check_report(r.out, m)
    check_written_last(r.out)
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["keyframes"] == m["refine_stats"]["keyframes"] >= 1


def _euroc(path):
    from gr_jax.data.euroc import read_euroc

    return read_euroc(path)


def _mono(run_cli, tum_dir, est):
    return run_cli("refine", tum_dir, "--trajectory", est.trajectory,
                   "--observations", est.observations)


def test_trajectory_mode_counts_lost_frames_and_aligns_sim3(run_cli, tum_dir, clip, estimate):
    r = _mono(run_cli, tum_dir, estimate)
    assert r.code == 0, r.stderr
    m = metrics(r.out)
    check_metrics(m, mode="trajectory", frames=N, depth=True)
    traj = m["trajectory"]
    assert traj["source"] == "file" and traj["align"] == "sim3"
    assert traj["lost_frames"] == len(DROPPED) and traj["tracked_frames"] == N - len(DROPPED)

    # trajectory.txt: one line per tracked frame, the injected poses brought to the network's
    # scale by scale_alignment (translations only).
    s = traj["scale_alignment"]
    assert isinstance(s, float) and s > 0
    t, T = read_tum_lines(r.out / "trajectory.txt")
    np.testing.assert_allclose(t, np.asarray(clip.timestamps)[estimate.posed], atol=1e-6)
    expect = estimate.T_wc.copy()
    expect[:, :3, 3] *= s
    np.testing.assert_allclose(T, expect, atol=POSE_ATOL)

    # ATE and RPE against ground truth over the tracked frames only; RPE never across the gap.
    gt = np.asarray(clip.gt_poses)[estimate.posed]
    a = ate(T, gt, "sim3")
    assert math.isclose(traj["ate_rmse"], a["rmse"], rel_tol=1e-4, abs_tol=1e-6)
    assert math.isclose(traj["scale"], a["scale"], rel_tol=1e-4)
    # Sim3 takes the aligned trajectory back to metres: its scale undoes scale_alignment up to
    # the estimate's random-walk error (a few mm over a ~0.2 m path).
    assert math.isclose(traj["scale"] * s, 1.0, rel_tol=0.1)
    consecutive = rpe_trans(T, gt, estimate.posed, traj["scale"], across_gaps=False)
    across = rpe_trans(T, gt, estimate.posed, traj["scale"], across_gaps=True)
    assert math.isclose(traj["rpe_trans"], consecutive, rel_tol=1e-3)
    assert not math.isclose(across, consecutive, rel_tol=1e-2)  # the check can tell them apart
    assert traj["rpe_rot_deg"] >= 0

    check_depth_pngs(r.out, np.asarray(clip.timestamps), gt_depth(clip, range(N)), m)
    text = check_report(r.out, m)
    assert "trajectory.png" in text
    check_written_last(r.out)


def test_monocular_scale_is_undone(run_cli, tum_dir, estimate, estimate_scaled):
    """The same estimate at SCALE x the size: scale alignment (paper Eq. 1) divides it out, so
    refinement sees the same poses and points and the refined depth scores the same."""
    base_run = _mono(run_cli, tum_dir, estimate)
    base = metrics(base_run.out)
    r = _mono(run_cli, tum_dir, estimate_scaled)
    assert r.code == 0, r.stderr
    m = metrics(r.out)
    s1, s2 = base["trajectory"]["scale_alignment"], m["trajectory"]["scale_alignment"]
    # Eq. 1 is linear in the map depths: s2 = s1 / SCALE up to float32 rounding of the depths.
    assert math.isclose(s2 * SCALE, s1, rel_tol=1e-5)
    _, T1 = read_tum_lines(base_run.out / "trajectory.txt")
    _, T2 = read_tum_lines(r.out / "trajectory.txt")
    np.testing.assert_allclose(T2, T1, atol=POSE_ATOL)
    # The aligned inputs agree to ~1e-6 relative, but Adam's normalised steps turn such
    # differences into lr-sized parameter changes: the refined metrics agree to 1e-3 - 1.2e-2
    # relative (measured on two renders of the clip, before and after its sensor model became
    # the canonical clip's), not to ulps. What a wrong alignment would leave is far larger:
    # SCALE itself (abs_rel > 1), or the pretrained network's own scale error |1 - s1|, had the
    # poses been taken as metric; the tolerance stays well below the latter.
    tol = 3e-2
    assert abs(1.0 - s1) > 2 * tol, s1  # else this clip could not tell that failure apart
    for block in ("refined", "refined_median_scaled", "pretrained"):
        for k, v in m["depth"][block].items():
            assert math.isclose(v, base["depth"][block][k], rel_tol=tol, abs_tol=1e-4), (
                block, k, v, base["depth"][block][k])
    # ATE after Sim3 is scale-free too.
    assert math.isclose(m["trajectory"]["ate_rmse"], base["trajectory"]["ate_rmse"],
                        rel_tol=1e-3, abs_tol=1e-6)


def test_metric_trajectory_with_points_is_not_rescaled(run_cli, euroc_dir, clip,
                                                       estimate_scaled):
    """--trajectory-scale metric takes the poses as metres: no scale alignment, SE3 ATE (so a
    trajectory SCALE x too large shows as a large error), trajectory.txt = the input poses."""
    est = estimate_scaled
    r = run_cli("refine", euroc_dir, "--trajectory", est.trajectory, "--points", est.points,
                "--trajectory-scale", "metric")
    assert r.code == 0, r.stderr
    m = metrics(r.out)
    check_metrics(m, mode="trajectory", frames=N, depth=True)
    traj = m["trajectory"]
    assert traj["align"] == "se3" and traj["scale_alignment"] is None
    assert traj["scale"] == 1.0 and traj["lost_frames"] == len(DROPPED)
    _, T = read_tum_lines(r.out / "trajectory.txt")
    np.testing.assert_allclose(T, est.T_wc, atol=POSE_ATOL)
    # SE3 cannot shrink the path: ATE ~ (SCALE - 1) x the path's RMS spread (Sim3 would fit it
    # to the estimate's few-mm noise).
    p = np.asarray(clip.gt_poses)[est.posed, :3, 3]
    spread = np.sqrt(np.mean(np.sum((p - p.mean(0)) ** 2, axis=1)))
    assert traj["ate_rmse"] > 0.5 * (SCALE - 1) * spread > 0.05, (traj["ate_rmse"], spread)
    check_report(r.out, m)
    check_written_last(r.out)


def test_run_without_ground_truth(run_cli, tum_no_gt, clip, estimate):
    """No depth.txt, no groundtruth.txt: the run finishes, every block it cannot measure is
    null, the mesh and depth PNGs are still written."""
    r = run_cli("run", tum_no_gt, "--trajectory", estimate.trajectory,
                "--observations", estimate.observations)
    assert r.code == 0, r.stderr
    m = metrics(r.out)
    check_metrics(m, mode="trajectory", frames=N, depth=False)
    traj = m["trajectory"]
    assert traj["lost_frames"] == len(DROPPED) and traj["align"] == "sim3"
    assert all(traj[k] is None for k in ("ate_rmse", "rpe_trans", "rpe_rot_deg", "scale"))
    assert traj["scale_alignment"] > 0 and m["mesh"] is None
    t, _ = read_tum_lines(r.out / "trajectory.txt")
    assert len(t) == N - len(DROPPED)
    check_depth_pngs(r.out, np.asarray(clip.timestamps), None, m)
    mesh = trimesh.load(r.out / "mesh.ply")
    assert len(mesh.vertices) > 100 and len(mesh.faces) > 100
    text = check_report(r.out, m)
    assert "trajectory.png" in text
    check_written_last(r.out)


@pytest.mark.parametrize("flag", ["--observations", "--points"])
def test_without_ground_truth_the_slam_runs_first_and_a_failure_names_the_fix(run_cli, tum_no_gt,
                                                                               flag):
    """No ground truth and no --trajectory: the SLAM runs first (said on stderr); on this
    16-frame clip it has no map points seen in 5 keyframes, a one-line error with the fix."""
    r = run_cli("refine", tum_no_gt)
    assert r.code == 2 and not (r.out / "metrics.json").exists()
    lines = [x for x in r.stderr.strip().splitlines() if "frame/s" not in x and "it/s" not in x]
    assert "running gr_jax's SLAM first" in lines[0] and "error:" in lines[-1]
    assert "the SLAM tracked" in lines[-1] and "--trajectory" in lines[-1] and flag in lines[-1]
    assert (r.out / "slam" / "metrics.json").is_file()
