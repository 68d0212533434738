"""`gr-jax slam` writes its outputs (registered by the lead in cli.COMMAND_MODULES)."""

import argparse
import json

import numpy as np
import pytest
from ci_model import CI_MODEL_ARGS

from gr_jax.slam import commands


@pytest.mark.slow
def test_slam_command_writes_trajectory_map_and_metrics(tmp_path, handheld_clip):
    sub = argparse.ArgumentParser().add_subparsers()
    commands.register(sub)
    parser = sub.choices["slam"]
    args = parser.parse_args(["synthetic:train/room_000", "--out", str(tmp_path),
                              "--frames", "60", "--set", "slam.n_features=600"])
    assert commands.run(args) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["frames"] == 60 and m["trajectory"]["tracked_frames"] > 40
    assert m["trajectory"]["ate_rmse"] < 0.05
    rows = np.loadtxt(tmp_path / "trajectory.txt")
    assert rows.shape == (m["trajectory"]["tracked_frames"], 8)
    assert (tmp_path / "map_points.ply").read_text().startswith("ply")
    assert (tmp_path / "trajectory.png").stat().st_size > 0
    assert m["trajectory"]["align"] == "sim3" and m["trajectory"]["scale"] > 0
    assert m["alignments"] == []  # one map: nothing aligned
    start = m["map_starts"][0]  # where it started: two tracked frames, the reference first
    assert len(m["map_starts"]) >= m["trajectory"]["maps"]  # a dropped map started too
    for key in ("reference_timestamp", "timestamp"):
        assert np.abs(rows[:, 0] - start[key]).min() < 1e-5  # the file keeps 6 decimals
    assert start["timestamp"] > start["reference_timestamp"] and start["points"] >= 50
    obs = np.loadtxt(tmp_path / "observations.txt")
    assert obs.ndim == 2 and obs.shape[1] == 4 and np.all(obs[:, 3] > 0)
    maps = np.loadtxt(tmp_path / "maps.txt").reshape(-1, 2)
    np.testing.assert_array_equal(maps[:, 0], rows[:, 0])  # one line per tracked frame
    assert m["trajectory"]["maps"] == len(np.unique(maps[:, 1]))


def test_map_summary_judges_the_largest_map_alone():
    rng = np.random.default_rng(0)
    n = 30
    gt = np.tile(np.eye(4), (n, 1, 1))
    gt[:, :3, 3] = np.cumsum(rng.normal(0, 0.05, (n, 3)), 0)
    poses = gt.copy()
    poses[20:, :3, 3] = 0.3 * gt[20:, :3, 3] + 5.0  # a second map: its own scale and origin
    tracked = np.ones(n, bool)
    tracked[18:20] = False
    maps = np.where(np.arange(n) < 20, 0, 1)
    maps[~tracked] = -1
    traj = {}
    commands._map_summary(traj, poses, gt, tracked, maps)
    assert traj["maps"] == 2 and traj["map_frames"] == [18, 10]
    assert traj["ate_largest_map"] < 1e-9
    one = {}
    commands._map_summary(one, poses, gt, tracked, np.where(tracked, 0, -1))
    assert one["maps"] == 1 and "ate_largest_map" not in one


@pytest.mark.parametrize("case", ["none_tracked", "gt_on_another_clock", "two_maps"])
def test_slam_command_warns_where_its_figures_mislead(case):
    n = 10
    gt = np.tile(np.eye(4), (n, 1, 1))
    tracked = np.ones(n, bool) if case != "none_tracked" else np.zeros(n, bool)
    traj = {"ate_rmse": 0.1 if case == "two_maps" else None,
            **({"maps": 2, "map_frames": [6, 4]} if case == "two_maps" else {})}
    if case == "gt_on_another_clock":
        gt[:] = np.nan
    with pytest.warns(UserWarning) as rec:
        commands._warn_about(traj, gt, tracked, n)
    text = " ".join(str(r.message) for r in rec)
    assert {"none_tracked": "no frame of 10", "gt_on_another_clock": "same clock",
            "two_maps": "2 maps"}[case] in text


def test_cli_warnings_are_one_line(capsys):
    import warnings

    from gr_jax import cli

    with warnings.catch_warnings():
        cli._one_line_warnings("gr-jax slam")
        warnings.warn("calibration.txt\n   not found", UserWarning, stacklevel=1)
    err = capsys.readouterr().err
    assert err == "gr-jax slam: warning: calibration.txt not found\n"


@pytest.mark.slow
def test_run_with_slam_has_no_ground_truth_in_its_path(tmp_path):
    """`gr-jax run --slam`: the SLAM runs first into OUT/slam/, refinement takes its trajectory
    and observations; ground truth is read by evaluation alone."""
    from gr_jax.cli import main

    out = tmp_path / "r"
    assert main(["run", *CI_MODEL_ARGS, "synthetic:train/room_000", "--frames", "60", "--slam",
                 "--out", str(out), "--set", "slam.n_features=600"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    s = json.loads((out / "slam" / "metrics.json").read_text())
    assert m["mode"] == "slam" and m["trajectory"]["source"] == "slam"
    assert m["trajectory"]["tracked_frames"] == s["trajectory"]["tracked_frames"] > 40
    assert m["trajectory"]["align"] == "sim3" and m["trajectory"]["scale_alignment"] > 0
    assert m["trajectory"]["ate_rmse"] < 0.1 and (out / "mesh.ply").stat().st_size > 0


def test_slam_and_trajectory_together_are_an_error(tmp_path, capsys):
    from gr_jax.cli import main

    traj = tmp_path / "t.txt"
    traj.write_text("0 0 0 0 0 0 0 1\n")
    assert main(["run", "synthetic:val/mav", "--slam", "--trajectory", str(traj), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--slam and --trajectory" in err
