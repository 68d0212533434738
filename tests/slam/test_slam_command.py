"""`gr-jax slam` writes its outputs (registered by the lead in cli.COMMAND_MODULES)."""

import argparse
import json

import numpy as np
import pytest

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
    obs = np.loadtxt(tmp_path / "observations.txt")
    assert obs.ndim == 2 and obs.shape[1] == 4 and np.all(obs[:, 3] > 0)
