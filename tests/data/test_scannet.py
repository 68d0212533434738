"""ScanNet export reader: colour/depth registration across resolutions, -inf poses, errors."""

import cv2
import numpy as np
import pytest

from gr_jax.data import open_sequence
from gr_jax.data.scannet import read_scannet

# ScanNet's typical intrinsics, at 1/8 of the colour (1296x968) and 1/8 of the depth (640x480).
K_COLOR = np.array([[1169.621094 / 8, 0, 646.295044 / 8], [0, 1167.105103 / 8, 489.927032 / 8],
                    [0, 0, 1]])
K_DEPTH = np.array([[577.590698 / 8, 0, 318.905426 / 8], [0, 578.729797 / 8, 242.683609 / 8],
                    [0, 0, 1]])
COLOR_SIZE, DEPTH_SIZE = (162, 121), (80, 60)


def pattern(x, y):
    """Smooth albedo as a function of normalised image coordinates (a fronto-parallel plane)."""
    return np.stack([0.5 + 0.4 * np.sin(5 * x) * np.cos(4 * y), 0.5 + 0.3 * np.cos(3 * x - y),
                     0.5 + 0.3 * np.sin(4 * y)], -1)


def view(K, size):
    W, H = size
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    return pattern((u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1])


def matrix_text(M):
    return "\n".join(" ".join(f"{v:.6f}" for v in row) for row in M) + "\n"


def scannet_folder(root, ids, poses, depth_m=2.0):
    for d in ("color", "depth", "pose", "intrinsic"):
        (root / d).mkdir(parents=True)
    rgb = np.round(view(K_COLOR, COLOR_SIZE)[..., ::-1] * 255).astype(np.uint8)
    for i, T in zip(ids, poses, strict=True):
        assert cv2.imwrite(str(root / "color" / f"{i}.jpg"), rgb, [cv2.IMWRITE_JPEG_QUALITY, 100])
        d = np.full(DEPTH_SIZE[::-1], depth_m * 1000, np.uint16)
        d[0, 0] = 0
        assert cv2.imwrite(str(root / "depth" / f"{i}.png"), d)
        (root / "pose" / f"{i}.txt").write_text(T if isinstance(T, str) else matrix_text(T))
    for name, K in (("color", K_COLOR), ("depth", K_DEPTH)):
        M = np.eye(4)
        M[:3, :3] = K
        (root / "intrinsic" / f"intrinsic_{name}.txt").write_text(matrix_text(M))
    return root


KNOWN = np.array([[0.0, -1, 0, 1.5], [1, 0, 0, -0.25], [0, 0, 1, 2], [0, 0, 0, 1]])
INF_POSE = "\n".join(["-inf -inf -inf -inf"] * 4) + "\n"


def test_colour_registered_to_depth_grid(tmp_path):
    root = scannet_folder(tmp_path / "scene0228_00", [0, 2, 10], [KNOWN, INF_POSE, np.eye(4)])
    seq = read_scannet(root)
    assert seq.name == "scene0228_00" and len(seq) == 3
    np.testing.assert_allclose(seq.timestamps, [0.0, 2 / 30, 10 / 30])
    assert seq.intrinsics.size == DEPTH_SIZE
    np.testing.assert_allclose(np.asarray(seq.intrinsics.K), K_DEPTH, rtol=1e-6)
    f = seq[0]
    assert f.rgb.shape == (60, 80, 3) and f.depth.shape == (60, 80)
    assert f.depth[0, 0] == 0 and np.allclose(f.depth.ravel()[1:], 2.0)
    err = np.abs(f.rgb - view(K_DEPTH, DEPTH_SIZE))[2:-2, 2:-2]
    assert np.median(err) < 0.01 and err.max() < 0.05
    resized = cv2.resize(cv2.imread(str(root / "color/0.jpg"))[..., ::-1].astype(np.float32)
                         / 255, DEPTH_SIZE, interpolation=cv2.INTER_AREA)
    naive = np.abs(resized - view(K_DEPTH, DEPTH_SIZE))[2:-2, 2:-2]
    assert np.median(naive) > 2 * np.median(err)  # plain resizing would misregister


def test_known_and_invalid_poses(tmp_path):
    root = scannet_folder(tmp_path / "s", [0, 1, 2], [KNOWN, INF_POSE, np.eye(4)])
    seq = open_sequence(root)
    np.testing.assert_allclose(seq[0].T_wc, KNOWN)
    assert seq[1].T_wc is None and np.all(np.isnan(seq.gt_poses[1]))
    np.testing.assert_allclose(seq.gt_poses[2], np.eye(4))
    assert seq[1].rgb.shape == (60, 80, 3)


def test_export_without_poses_opens_for_slam(tmp_path):
    import shutil

    root = scannet_folder(tmp_path / "scene0000_00", [0, 1], [KNOWN, KNOWN])
    shutil.rmtree(root / "pose")  # no ground truth: SLAM needs none
    seq = open_sequence(root)
    assert len(seq) == 2 and seq.gt_poses is None and seq[0].T_wc is None


def test_missing_depth_intrinsics_falls_back_to_rescaled_colour(tmp_path):
    root = scannet_folder(tmp_path / "s", [0], [KNOWN])
    (root / "intrinsic" / "intrinsic_depth.txt").unlink()
    seq = read_scannet(root)
    sx = DEPTH_SIZE[0] / COLOR_SIZE[0]
    assert float(seq.intrinsics.fx) == pytest.approx(K_COLOR[0, 0] * sx, rel=1e-6)
    assert float(seq.intrinsics.cx) == pytest.approx((K_COLOR[0, 2] + 0.5) * sx - 0.5, rel=1e-6)
    assert seq._affine is None


def test_missing_and_corrupt_files_raise_one_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="ScanNet: color/ not found"):
        read_scannet(tmp_path)
    root = scannet_folder(tmp_path / "s", [0, 1], [KNOWN, KNOWN])
    (root / "pose" / "1.txt").write_text("1 0 0\n0 1 0\n")
    with pytest.raises(ValueError, match=r"pose/1.txt is not a 4x4 matrix"):
        read_scannet(root)
    (root / "pose" / "1.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"ScanNet: pose/1.txt not found"):
        read_scannet(root)
    (root / "pose" / "1.txt").write_text(matrix_text(KNOWN))
    (root / "depth" / "1.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"depth/1.png not found"):
        read_scannet(root)
    assert cv2.imwrite(str(root / "depth" / "1.png"), np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(ValueError, match=r"1.png must be single-channel 16-bit"):
        read_scannet(root)[1]
    (root / "intrinsic" / "intrinsic_color.txt").unlink()
    with pytest.raises(FileNotFoundError, match="intrinsic/intrinsic_color.txt not found"):
        read_scannet(root)
    for f in (root / "color").iterdir():
        f.unlink()
    with pytest.raises(ValueError, match="holds no images"):
        read_scannet(root)
