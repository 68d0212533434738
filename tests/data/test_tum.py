"""TUM RGB-D reader / writer: round trip, associate.py matching, intrinsics, errors."""

import cv2
import numpy as np
import pytest

from gr_jax.data import open_sequence
from gr_jax.data.files import associate
from gr_jax.data.tum import FREIBURG, read_tum, write_tum
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.poses import matrix_from_tum
from gr_jax.geometry.poses_np import quat_from_pose


def associate_reference(first, second, offset, max_difference):
    """TUM's associate.py algorithm, written as there (quadratic)."""
    first_keys, second_keys = list(first), list(second)
    potential = sorted((abs(a - (b + offset)), a, b) for a in first_keys for b in second_keys
                       if abs(a - (b + offset)) < max_difference)
    matches = []
    for _, a, b in potential:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    return sorted(matches)


def write_png(path, img):
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), img)


def tum_folder(root, t_rgb, t_depth, gt=None, shuffle_rng=None, size=(8, 6)):
    """Hand-written TUM folder: 3 comment lines, optional shuffled lines, tiny images."""
    W, H = size
    lines = {"rgb.txt": [], "depth.txt": []}
    for t in t_rgb:
        write_png(root / "rgb" / f"{t:.6f}.png", np.full((H, W, 3), 100, np.uint8))
        lines["rgb.txt"].append(f"{t:.6f} rgb/{t:.6f}.png")
    for t in t_depth:
        write_png(root / "depth" / f"{t:.6f}.png", np.full((H, W), 5000, np.uint16))
        lines["depth.txt"].append(f"{t:.6f} depth/{t:.6f}.png")
    if gt is not None:
        t_gt, T_gt = gt
        p, q = quat_from_pose(T_gt, "xyzw")
        lines["groundtruth.txt"] = [f"{t:.4f} " + " ".join(f"{v:.10f}" for v in (*pp, *qq))
                                    for t, pp, qq in zip(t_gt, p, q, strict=True)]
    for name, ls in lines.items():
        if shuffle_rng is not None:
            shuffle_rng.shuffle(ls)
        header = f"# {name}\n# file: 'rgbd_dataset_freiburg1_xyz.bag'\n# timestamp data\n"
        (root / name).write_text(header + "\n".join(ls) + "\n")
    (root / "calibration.txt").write_text("100 100 3.5 2.5\n")
    return root


def test_round_trip_exact(tmp_path, make_seq):
    seq = make_seq(n=6)
    out = write_tum(seq, tmp_path / "export")
    back = read_tum(out)
    assert len(back) == len(seq)
    np.testing.assert_allclose(back.timestamps, seq.timestamps, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(back.intrinsics.K), np.asarray(seq.intrinsics.K))
    assert back.distortion is None
    np.testing.assert_allclose(back.gt_poses, seq.gt_poses, atol=1e-6)
    for i in range(len(seq)):
        a, b = seq[i], back[i]
        np.testing.assert_allclose(b.rgb, a.rgb, atol=0.5 / 255 + 1e-6)
        valid = np.isfinite(a.depth) & (a.depth > 0)
        # half a 16-bit step (1 / 5000 m) plus float32 rounding of the metres on both ends
        slack = 4 * np.spacing(np.float32(a.depth[valid].max()))
        np.testing.assert_allclose(b.depth[valid], a.depth[valid], atol=0.5 / 5000 + slack)
        assert np.all(b.depth[~valid] == 0)
        np.testing.assert_allclose(b.T_wc, a.T_wc, atol=1e-6)
    assert type(open_sequence(out)) is type(back)


def test_byte_order_mark_is_not_part_of_the_first_line(tmp_path, make_seq):
    seq = make_seq(n=3)
    out = write_tum(seq, tmp_path / "export")
    for name in ("rgb.txt", "groundtruth.txt"):  # an editor that writes a UTF-8 BOM
        f = out / name
        f.write_bytes(b"\xef\xbb\xbf" + f.read_bytes())
    back = read_tum(out)
    np.testing.assert_allclose(back.timestamps, seq.timestamps, atol=1e-6)
    np.testing.assert_allclose(back.gt_poses, seq.gt_poses, atol=1e-6)


def test_file_name_with_a_space_is_named_not_cut(tmp_path, make_seq):
    out = write_tum(make_seq(n=2), tmp_path / "export")
    lines = (out / "rgb.txt").read_text().splitlines()
    lines[-1] = lines[-1].replace("rgb/", "rgb/my ")
    (out / "rgb.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"got 3 fields .*\(a file name with a space"):
        read_tum(out)


def test_nanosecond_stamps_are_an_error_not_seconds(tmp_path, make_seq):
    out = write_tum(make_seq(n=2), tmp_path / "export")
    rows = [line.split() for line in (out / "rgb.txt").read_text().splitlines()
            if not line.startswith("#")]
    (out / "rgb.txt").write_text("".join(f"{int(float(t) * 1e9) + 1403636579763555584} {f}\n"
                                         for t, f in rows))
    with pytest.raises(ValueError, match="look like nanoseconds"):
        read_tum(out)


def test_written_files_carry_tum_headers(tmp_path, make_seq):
    seq = make_seq(n=2)
    out = write_tum(seq, tmp_path / "e")
    for name in ("rgb.txt", "depth.txt", "groundtruth.txt"):
        lines = (out / name).read_text().splitlines()
        assert all(s.startswith("#") for s in lines[:3])
        assert not lines[3].startswith("#")
    assert (out / "calibration.txt").read_text().splitlines()[1] == "40.5 41.25 15.75 11.5"


def test_depth_out_of_range_written_invalid(tmp_path, make_seq):
    seq = make_seq(n=1)
    seq._depth[0][:] = 20.0  # beyond 65535 / 5000 m
    back = read_tum(write_tum(seq, tmp_path / "e"))
    assert np.all(back[0].depth == 0)


def test_known_pose_line(tmp_path):
    root = tum_folder(tmp_path / "s", [1.0], [1.0])
    (root / "groundtruth.txt").write_text(
        "# ground truth trajectory\n# file: x\n# timestamp tx ty tz qx qy qz qw\n"
        "1.0000 1.0 2.0 3.0 0.0 0.0 0.7071068 0.7071068\n")
    T = read_tum(root)[0].T_wc
    expected = np.array([[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], float)
    np.testing.assert_allclose(T, expected, atol=1e-7)
    jax_T = np.asarray(matrix_from_tum(np.array([1.0, 2, 3, 0, 0, 0.7071068, 0.7071068])))
    np.testing.assert_allclose(T, jax_T, atol=1e-5)


def test_association_matches_associate_py_on_offset_unsorted_stamps(tmp_path, analytic):
    rng = np.random.default_rng(0)
    t_rgb = 100.0 + np.arange(40) / 30.0 + rng.normal(0, 0.002, 40)
    t_depth = np.delete(t_rgb + 0.011 + rng.normal(0, 0.004, 40), [5, 6, 20])
    t_gt = np.round(99.9 + np.arange(200) * 0.01 + 0.0037, 4)
    t_gt = np.delete(t_gt, np.arange(60, 80))  # a tracking gap
    root = tum_folder(tmp_path / "rgbd_dataset_freiburg1_xyz", t_rgb, t_depth,
                      gt=(t_gt, analytic(t_gt)), shuffle_rng=rng)
    with pytest.warns(UserWarning, match=r"of 40 rgb.txt images have no depth.txt stamp"):
        seq = read_tum(root)
    mono = read_tum(root, use_depth=False)  # monocular: every rgb image, in stamp order
    np.testing.assert_allclose(mono.timestamps, np.sort(np.round(t_rgb, 6)), atol=1e-6)
    assert mono[0].depth is None
    r = {float(f"{t:.6f}"): 0 for t in t_rgb}
    d = {float(f"{t:.6f}"): 0 for t in t_depth}
    ref = associate_reference(r, d, 0.0, 0.02)
    assert len(seq) == len(ref) < len(t_rgb)
    np.testing.assert_array_equal(seq.timestamps, [a for a, _ in ref])
    g = {float(f"{t:.4f}"): 0 for t in t_gt}
    ref_gt = dict(associate_reference({a: 0 for a, _ in ref}, g, 0.0, 0.02))
    for i, t in enumerate(seq.timestamps):
        if t in ref_gt:
            np.testing.assert_allclose(seq[i].T_wc, analytic(np.array([ref_gt[t]]))[0],
                                       atol=1e-8)
        else:
            assert seq[i].T_wc is None and np.all(np.isnan(seq.gt_poses[i]))
    assert any(t not in ref_gt for t in seq.timestamps)
    assert seq.gt_trajectory[0].shape == (len(t_gt),)
    # every rgb image, depth where associate.py matched one: numbered as the monocular reader
    every = read_tum(root, drop_unmatched=False)
    np.testing.assert_array_equal(every.timestamps, mono.timestamps)
    matched = {a for a, _ in ref}
    for i, t in enumerate(every.timestamps):
        f = every[i]
        assert (f.depth is not None) == (t in matched), t
        if f.depth is not None:
            np.testing.assert_allclose(f.depth, 1.0)


def test_interpolated_ground_truth_is_slerp(tmp_path, analytic):
    t_rgb = 100.0 + np.arange(20) / 30.0
    t_gt = 99.95 + np.arange(100) * 0.01 + 0.0043
    t_gt = np.delete(t_gt, np.arange(40, 50))
    t_gt = np.round(t_gt, 4)
    root = tum_folder(tmp_path / "s", t_rgb, t_rgb, gt=(t_gt, analytic(t_gt)))
    seq = read_tum(root, interpolate_gt=True)
    inside_gap = (seq.timestamps > t_gt[39]) & (seq.timestamps < t_gt[40])
    assert inside_gap.any()
    ok = ~inside_gap
    np.testing.assert_allclose(seq.gt_poses[ok], analytic(seq.timestamps[ok]), atol=1e-8)
    assert np.all(np.isnan(seq.gt_poses[inside_gap]))


def test_greedy_unique_matching():
    a = np.array([1.000, 1.004, 2.0])
    b = np.array([1.003, 2.019, 2.5])
    i, j = associate(a, b, 0.02)
    assert list(zip(i, j, strict=True)) == [(1, 0), (2, 1)]
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = np.unique(np.round(rng.uniform(0, 2, 30), 3))
        b = np.unique(np.round(rng.uniform(0, 2, 25), 3))
        i, j = associate(a, b, 0.03, offset=0.01)
        ref = associate_reference(list(a), list(b), 0.01, 0.03)
        assert [(a[x], b[y]) for x, y in zip(i, j, strict=True)] == ref


@pytest.mark.parametrize("folder,idx", [("rgbd_dataset_freiburg1_desk", 1),
                                         ("rgbd_dataset_freiburg2_xyz", 2),
                                         ("fr3_office", 3)])
def test_freiburg_intrinsics_by_folder_name(tmp_path, folder, idx):
    root = tum_folder(tmp_path / folder, [1.0], [1.0], size=(64, 48))
    (root / "calibration.txt").unlink()
    params, dist = FREIBURG[idx]
    raw = read_tum(root, undistort=False)
    s = 64 / 640
    np.testing.assert_allclose([raw.intrinsics.fx, raw.intrinsics.cx],
                               [params[0] * s, (params[2] + 0.5) * s - 0.5], rtol=1e-6)
    if dist is None:
        assert raw.distortion is None
    else:
        np.testing.assert_allclose(raw.distortion, dist)
        und = read_tum(root)
        assert und.distortion is None and und[0].rgb.shape == (48, 64, 3)
        assert float(und.intrinsics.fx) != pytest.approx(float(raw.intrinsics.fx))


def test_unknown_folder_warns_and_uses_ros_default(tmp_path):
    root = tum_folder(tmp_path / "mystery", [1.0], [1.0], size=(640, 480))
    (root / "calibration.txt").unlink()
    with pytest.warns(UserWarning, match="ROS default"):
        seq = read_tum(root)
    assert float(seq.intrinsics.fx) == 525.0 and float(seq.intrinsics.cx) == 319.5


def test_undistortion_moves_pixels_to_pinhole_positions(tmp_path):
    W, H = 160, 120
    dist = np.array(FREIBURG[1][1])
    K = np.array([[130.0, 0, 79.5], [0, 130.0, 59.5], [0, 0, 1]])
    root = tum_folder(tmp_path / "s", [1.0], [1.0], size=(W, H))
    (root / "calibration.txt").write_text(" ".join(map(str, [130, 130, 79.5, 59.5, *dist])))
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    und = cv2.undistortPoints(np.stack([u, v], -1).reshape(-1, 1, 2), K, dist).reshape(H, W, 2)
    pattern = lambda x, y: 0.5 + 0.4 * np.sin(6 * x) * np.cos(5 * y)
    raw = pattern(und[..., 0], und[..., 1])
    write_png(root / "rgb" / "1.000000.png", np.round(np.repeat(raw[..., None], 3, 2) * 255)
              .astype(np.uint8))
    seq = read_tum(root)
    Kn = np.asarray(seq.intrinsics.K, np.float64)
    expected = pattern((u - Kn[0, 2]) / Kn[0, 0], (v - Kn[1, 2]) / Kn[1, 1])
    err = np.abs(seq[0].rgb[..., 0] - expected)[5:-5, 5:-5]
    assert np.median(err) < 0.01 and np.percentile(err, 99) < 0.05


def test_missing_files_raise_one_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="TUM: rgb.txt not found"):
        read_tum(tmp_path)
    root = tum_folder(tmp_path / "s", [1.0, 2.0], [1.0, 2.0])
    (root / "rgb" / "2.000000.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"rgb/2.000000.png \(listed in rgb.txt\)"):
        read_tum(root)


def test_corrupt_files_raise_one_clear_error(tmp_path):
    root = tum_folder(tmp_path / "s", [1.0, 2.0], [1.0, 2.0])
    (root / "groundtruth.txt").write_text("# gt\n1.0 0 0 0 0 0 0\n")
    with pytest.raises(ValueError, match="groundtruth.txt line 2") as e:
        read_tum(root)
    assert e.value.__cause__ is None and e.value.__suppress_context__
    (root / "groundtruth.txt").write_text("1.0 0 0 0 0 0 0 0\n")
    with pytest.raises(ValueError, match="invalid pose"):
        read_tum(root)
    (root / "groundtruth.txt").unlink()
    (root / "rgb" / "2.000000.png").write_bytes(b"not a png")
    seq = read_tum(root)
    with pytest.raises(ValueError, match="cannot read image .*2.000000.png"):
        seq[1]
    (root / "depth" / "1.000000.png").write_bytes(np.zeros(7, np.uint8).tobytes())
    with pytest.raises(ValueError, match="cannot read depth image .*1.000000.png"):
        seq[0]
    (root / "calibration.txt").write_text("1 2 3\n")
    with pytest.raises(ValueError, match="calibration.txt"):
        read_tum(root)


def test_empty_and_unmatched_sequences_raise(tmp_path):
    root = tum_folder(tmp_path / "s", [1.0], [1.5])
    with pytest.raises(ValueError, match="no stamp of rgb.txt has a depth.txt stamp"):
        read_tum(root)
    assert read_tum(root, drop_unmatched=False)[0].depth is None  # monocular: still a frame
    (root / "rgb.txt").write_text("# only comments\n")
    with pytest.raises(ValueError, match="lists no images"):
        read_tum(root)


def test_explicit_intrinsics_override_calibration(tmp_path):
    root = tum_folder(tmp_path / "s", [1.0], [1.0])
    intr = Intrinsics.create(9.0, 9.5, 3.25, 2.75, 8, 6)
    seq = read_tum(root, intrinsics=intr)
    np.testing.assert_array_equal(np.asarray(seq.intrinsics.K), np.asarray(intr.K))
    with pytest.raises(ValueError, match="intrinsics are for"):
        read_tum(root, intrinsics=Intrinsics.create(9.0, 9.5, 3.25, 2.75, 16, 12))


def test_open_sequence_rejects_unknown_folders(tmp_path):
    with pytest.raises(FileNotFoundError, match="is not a directory"):
        open_sequence(tmp_path / "nope")
    with pytest.raises(ValueError, match="not a TUM .* EuRoC .* or ScanNet"):
        open_sequence(tmp_path)
    with pytest.raises(FileNotFoundError, match="TUM: .* is not a folder"):
        read_tum(tmp_path / "nope")
