"""The run folder: stale metrics.json removed first, written last and atomically, JSON-safe."""

import json

import numpy as np
import pytest

from gr_jax.data.tum import read_trajectory
from gr_jax.outputs import start_output, write_metrics, write_tum_trajectory


def test_start_removes_a_stale_metrics_file(tmp_path):
    (tmp_path / "metrics.json").write_text("{}")
    (tmp_path / "metrics.json.tmp").write_text("{")
    start_output(tmp_path)
    assert not (tmp_path / "metrics.json").exists()
    assert not (tmp_path / "metrics.json.tmp").exists()


def test_out_that_is_a_file_is_a_clear_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        start_output(f)


def test_metrics_non_finite_become_null(tmp_path):
    write_metrics(tmp_path, {"a": float("nan"), "b": [np.float32(1.5), float("inf")],
                             "c": {"d": np.int64(3)}})
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m == {"a": None, "b": [1.5, None], "c": {"d": 3}}
    assert not (tmp_path / "metrics.json.tmp").exists()


def test_trajectory_skips_lost_frames_and_reads_back(tmp_path):
    T = np.tile(np.eye(4), (4, 1, 1))
    T[:, :3, 3] = np.arange(12).reshape(4, 3)
    T[2] = np.nan
    n = write_tum_trajectory(tmp_path / "t.txt", np.array([1.0, 2.0, 3.0, 4.0]), T)
    assert n == 3
    t, back = read_trajectory(tmp_path / "t.txt")
    np.testing.assert_array_equal(t, [1.0, 2.0, 4.0])
    np.testing.assert_allclose(back, T[[0, 1, 3]], atol=1e-9)
