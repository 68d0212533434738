"""`gr-jax make-synthetic`: listing, errors, and exports that read back through the real readers."""

import cv2
import numpy as np
import pytest

from gr_jax.cli import main
from gr_jax.data.euroc import read_euroc
from gr_jax.data.synthetic import load_sequence
from gr_jax.data.tum import read_tum

ARGS = ["--split", "test", "--name", "handheld", "--width", "64", "--height", "48",
        "--frames", "3"]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GR_JAX_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_list_prints_every_split(capsys):
    assert main(["make-synthetic", "--list"]) == 0
    out = capsys.readouterr().out
    assert "test:" in out and "degenerate_static" in out and "room_047" in out


def test_bad_requests_fail_clearly(capsys, cache):
    assert main(["make-synthetic", "--split", "test", "--name", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["make-synthetic", "--name", "fast", "--format", "tum"]) == 2
    assert "--out" in capsys.readouterr().err


def test_preview_grid(cache):
    out = cache / "grid.png"
    assert main(["make-synthetic", *ARGS, "--preview", str(out)]) == 0
    img = cv2.imread(str(out))
    # one 64x48 column (RGB over depth) plus the 56-pixel colour bar beside the depth half
    assert img.shape == (96, 64 + 56, 3) and img[:, :64].std() > 10
    assert np.all(img[:48, 64:] == 255) and img[48:, 64:78].std() > 10


def test_tum_and_euroc_exports_read_back(cache):
    seq = load_sequence("test", "handheld", width=64, height=48, num_frames=3, progress=False)
    assert main(["make-synthetic", *ARGS, "--format", "tum", "--out", str(cache / "tum")]) == 0
    tum = read_tum(cache / "tum" / "handheld")
    assert len(tum) == 3
    np.testing.assert_allclose(tum.gt_poses, seq.gt_poses, atol=1e-6)
    # half a 16-bit step (1 / 5000 m) plus float32 rounding of the metres on both ends
    slack = 4 * np.spacing(np.float32(seq[1].depth.max()))
    np.testing.assert_allclose(tum[1].depth, seq[1].depth, atol=0.5 / 5000 + slack)
    assert np.abs(tum[1].rgb - seq[1].rgb).max() <= 1 / 255 + 1e-6

    assert main(["make-synthetic", *ARGS, "--format", "euroc", "--out",
                 str(cache / "euroc")]) == 0
    euroc = read_euroc(cache / "euroc" / "handheld", gt_depth=False)
    assert len(euroc) == 3
    np.testing.assert_allclose(euroc.gt_poses, seq.gt_poses, atol=1e-6)
    np.testing.assert_allclose(euroc.T_cam_imu, seq.T_cam_imu, atol=1e-9)
    assert len(euroc.imu) >= len(seq.imu) - 1
    assert (cache / "euroc" / "handheld" / "mav0" / "pointcloud0" / "data.ply").is_file()
