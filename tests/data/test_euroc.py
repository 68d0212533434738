"""EuRoC ASL reader / writer: round trip, T_wc = T_WB T_BS, rectification, GT depth, errors."""

import cv2
import numpy as np
import pytest
import trimesh

from gr_jax.data import open_sequence
from gr_jax.data.euroc import project_depth, read_euroc, write_euroc
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.poses_np import invert_poses, quat_from_pose

# cam0 of the real dataset (sensor.yaml of V1_01_easy).
T_BS_CAM0 = np.array([
    [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
    [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
    [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
    [0.0, 0.0, 0.0, 1.0]])
DIST_CAM0 = [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]


def sensor_yaml(T_BS, K=(458.654, 457.296, 367.215, 248.375), size=(752, 480), dist=DIST_CAM0):
    data = ",\n         ".join(", ".join(repr(float(v)) for v in r) for r in T_BS)
    return ("%YAML:1.0\n# General sensor definitions.\nsensor_type: camera\n"
            "comment: VI-Sensor cam0 (MT9M034)\n\n# Sensor extrinsics wrt. the body-frame.\n"
            f"T_BS:\n  cols: 4\n  rows: 4\n  data: [{data}]\n\n"
            f"rate_hz: 20\nresolution: [{size[0]}, {size[1]}]\ncamera_model: pinhole\n"
            f"intrinsics: [{', '.join(map(str, K))}] #fu, fv, cu, cv\n"
            "distortion_model: radial-tangential\n"
            f"distortion_coefficients: [{', '.join(map(str, dist))}]\n")


def euroc_folder(root, cam_ns, gt=None, T_BS=None, size=(16, 12), K=(20.0, 20.0, 7.5, 5.5),
                 dist=(0, 0, 0, 0), shuffle_rng=None, images=None):
    """Hand-written mav0/ with real headers; gt = (ns [K], T_WB [K, 4, 4]) written wxyz."""
    T_BS = np.eye(4) if T_BS is None else T_BS
    cam = root / "mav0" / "cam0"
    (cam / "data").mkdir(parents=True)
    W, H = size
    for k, n in enumerate(cam_ns):
        img = np.full((H, W), 90, np.uint8) if images is None else images[k]
        assert cv2.imwrite(str(cam / "data" / f"{n}.png"), img)
    rows = [f"{n},{n}.png" for n in cam_ns]
    if shuffle_rng is not None:
        shuffle_rng.shuffle(rows)
    (cam / "data.csv").write_text("#timestamp [ns],filename\n" + "\n".join(rows) + "\n")
    (cam / "sensor.yaml").write_text(sensor_yaml(T_BS, K, size, dist))
    if gt is not None:
        g = root / "mav0" / "state_groundtruth_estimate0"
        g.mkdir()
        p, q = quat_from_pose(gt[1], "wxyz")
        rows = [f"{n}," + ",".join(f"{v:.12f}" for v in (*pp, *qq)) + ",0,0,0,0,0,0,0,0,0"
                for n, pp, qq in zip(gt[0], p, q, strict=True)]
        if shuffle_rng is not None:
            shuffle_rng.shuffle(rows)
        (g / "data.csv").write_text(
            "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
            "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
            "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
            "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n"
            + "\n".join(rows) + "\n")
    return root


def test_round_trip_exact(tmp_path, make_seq):
    T_cam_imu = invert_poses(T_BS_CAM0)
    seq = make_seq(n=5, imu=True, mesh=True, T_cam_imu=T_cam_imu)
    out = write_euroc(seq, tmp_path / "V9_01", n_points=5000, color=True)
    back = read_euroc(out)
    assert back.name == "V9_01" and len(back) == len(seq)
    assert back.timestamps_ns.dtype == np.int64
    np.testing.assert_allclose(back.timestamps, seq.timestamps, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(back.intrinsics.K), np.asarray(seq.intrinsics.K))
    assert back.distortion is None
    np.testing.assert_allclose(back.T_cam_imu, T_cam_imu, atol=1e-12)
    np.testing.assert_allclose(back.gt_poses, seq.gt_poses, atol=1e-6)
    np.testing.assert_allclose(back.imu, seq.imu, atol=1e-9)
    for i in range(len(seq)):
        a, b = seq[i], back[i]
        np.testing.assert_allclose(b.rgb, a.rgb, atol=0.5 / 255 + 1e-6)
        np.testing.assert_allclose(b.T_wc, a.T_wc, atol=1e-6)
        np.testing.assert_allclose(b.imu, a.imu, atol=1e-9)
        assert b.depth is not None and b.depth.shape == a.rgb.shape[:2]
    pts = back.gt_points
    assert pts.shape == (5000, 3)
    half = np.array([2.0, 1.5, 1.25])
    np.testing.assert_allclose(np.max(np.abs(pts) / half, axis=1), 1.0, atol=1e-5)
    assert type(open_sequence(out)) is type(back)
    assert len(open_sequence(out / "mav0")) == len(seq)
    # a frame range keeps the scan, the ground-truth samples and the ns stamps
    part = open_sequence(out, start=1, frames=3)
    assert len(part) == 3
    np.testing.assert_array_equal(part.gt_points, pts)
    np.testing.assert_array_equal(part.gt_trajectory[0], back.gt_trajectory[0])
    np.testing.assert_array_equal(part.timestamps_ns, back.timestamps_ns[1:4])


def test_default_export_is_grayscale_like_euroc(tmp_path, make_seq):
    seq = make_seq(n=2)
    out = write_euroc(seq, tmp_path / "e")
    raw = cv2.imread(str(next((out / "mav0/cam0/data").glob("*.png"))), cv2.IMREAD_UNCHANGED)
    assert raw.ndim == 2
    assert (out / "mav0/cam0/sensor.yaml").read_text().startswith("%YAML:1.0\n")
    b = read_euroc(out)[0]
    gray = seq[0].rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    np.testing.assert_allclose(b.rgb[..., 0], gray, atol=1.0 / 255 + 1e-6)
    assert np.all(b.rgb[..., 0] == b.rgb[..., 2])
    assert b.depth is None and read_euroc(out).imu is None


def test_body_ground_truth_written_and_camera_pose_composed(tmp_path, make_seq):
    T_cam_imu = invert_poses(T_BS_CAM0)
    seq = make_seq(n=4, T_cam_imu=T_cam_imu)
    out = write_euroc(seq, tmp_path / "e")
    rows = [r.split(",") for r in (out / "mav0/state_groundtruth_estimate0/data.csv")
            .read_text().splitlines()[1:]]
    vals = np.array(rows, np.float64)
    assert vals.shape == (4, 17) and np.all(vals[:, 11:] == 0)
    T_WB = seq.gt_poses @ np.linalg.inv(T_BS_CAM0)
    np.testing.assert_allclose(vals[:, 1:4], T_WB[:, :3, 3], atol=1e-9)
    v = np.gradient(T_WB[:, :3, 3], seq.timestamps, axis=0)
    np.testing.assert_allclose(vals[:, 8:11], v, atol=1e-6)
    np.testing.assert_allclose(read_euroc(out).gt_poses, T_WB @ T_BS_CAM0, atol=1e-6)


def test_known_pose_line_wxyz_and_T_BS(tmp_path):
    ns = [1_403_636_579_763_555_584]
    for T_BS in (np.eye(4), T_BS_CAM0):
        root = euroc_folder(tmp_path / f"s{int(T_BS[0, 0])}", ns, T_BS=T_BS)
        g = root / "mav0" / "state_groundtruth_estimate0"
        g.mkdir()
        (g / "data.csv").write_text(
            "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
            "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1]\n"
            f"{ns[0]},1.0,2.0,3.0,0.7071068,0.0,0.0,0.7071068,0,0,0\n")
        T_WB = np.array([[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], float)
        seq = read_euroc(root)
        assert seq.timestamps[0] == pytest.approx(1403636579.763555584, abs=1e-6)
        np.testing.assert_allclose(seq[0].T_wc, T_WB @ T_BS, atol=1e-7)


def test_unaligned_unsorted_ground_truth_is_interpolated(tmp_path, analytic):
    rng = np.random.default_rng(5)
    t0 = 1_403_636_579_000_000_000
    cam_ns = t0 + np.arange(12) * 50_000_000 + 1_234_567
    gt_ns = t0 + 60_000_000 + np.arange(150) * 5_000_000 + 777
    T_WB = analytic(100.0 + (gt_ns - t0) * 1e-9)
    root = euroc_folder(tmp_path / "V1_01_easy", cam_ns, gt=(gt_ns, T_WB), T_BS=T_BS_CAM0,
                        shuffle_rng=rng)
    seq = read_euroc(root)
    np.testing.assert_array_equal(seq.timestamps_ns, cam_ns)
    t = 100.0 + (cam_ns - t0) * 1e-9
    inside = (cam_ns >= gt_ns[0]) & (cam_ns <= gt_ns[-1])
    assert (~inside).sum() == 2
    np.testing.assert_allclose(seq.gt_poses[inside], analytic(t[inside]) @ T_BS_CAM0, atol=1e-6)
    assert seq[0].T_wc is None and np.all(np.isnan(seq.gt_poses[~inside]))
    t_gt, T_gt = seq.gt_trajectory
    np.testing.assert_allclose(T_gt, T_WB @ T_BS_CAM0, atol=1e-9)


def test_rectification_maps_to_pinhole(tmp_path):
    W, H = 188, 120
    K = np.array([[458.654 / 4, 0, 367.215 / 4], [0, 457.296 / 4, 248.375 / 4], [0, 0, 1]])
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    und = cv2.undistortPoints(np.stack([u, v], -1).reshape(-1, 1, 2), K,
                              np.array(DIST_CAM0)).reshape(H, W, 2)
    pattern = lambda x, y: 0.5 + 0.4 * np.sin(7 * x) * np.cos(6 * y)
    img = np.round(pattern(und[..., 0], und[..., 1]) * 255).astype(np.uint8)
    root = euroc_folder(tmp_path / "s", [10, 20], size=(W, H), images=[img, img],
                        K=(K[0, 0], K[1, 1], K[0, 2], K[1, 2]), dist=DIST_CAM0)
    raw = read_euroc(root, rectify=False)
    np.testing.assert_allclose(raw.distortion, DIST_CAM0)
    np.testing.assert_allclose(np.asarray(raw.intrinsics.K), K, rtol=1e-6)
    seq = read_euroc(root)
    assert seq.distortion is None
    new_K, _ = cv2.getOptimalNewCameraMatrix(K, np.array(DIST_CAM0), (W, H), 0.0, (W, H))
    np.testing.assert_allclose(np.asarray(seq.intrinsics.K), new_K, rtol=1e-6)
    Kn = new_K
    expected = pattern((u - Kn[0, 2]) / Kn[0, 0], (v - Kn[1, 2]) / Kn[1, 1])
    err = np.abs(seq[0].rgb[..., 0] - expected)[3:-3, 3:-3]
    assert np.median(err) < 0.01 and np.percentile(err, 99) < 0.05


def plane_points(z, half, step):
    g = np.arange(-half, half + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    return np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1)


def test_projected_depth_of_known_planes():
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]])
    front = plane_points(2.0, 1.2, 0.005)
    front = front[front[:, 0] < 0.0]  # covers the left half of the view only
    back = plane_points(4.0, 3.0, 0.01)
    pts = np.concatenate([back, front]).astype(np.float32)
    T_wc = np.eye(4)
    depth = project_depth(pts, T_wc, K, (32, 24))
    u = np.arange(32)
    left = u < 15.5 - 0.5
    right = u > 15.5 + 0.5
    np.testing.assert_allclose(depth[:, left], 2.0, atol=1e-6)
    np.testing.assert_allclose(depth[:, right], 4.0, atol=1e-6)
    T_wc = np.eye(4)
    T_wc[:3, 3] = [0.0, 0.0, -1.0]  # step back: the planes are 1 m farther
    depth = project_depth(pts, T_wc, K, (32, 24))
    assert np.all(np.isin(np.round(depth, 5), [3.0, 5.0]))
    assert project_depth(pts, np.diag([1.0, 1.0, -1.0, 1.0]) @ np.diag([-1.0, 1, 1, 1]),
                         K, (32, 24)).max() == 0  # all points behind the camera


def test_occlusion_filter_drops_background_seen_through_sparse_foreground():
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]])
    front = plane_points(2.0, 1.2, 0.12)  # ~1.8 px apart: gaps between the points
    front = front[front[:, 0] < 0.0]
    pts = np.concatenate([plane_points(4.0, 3.0, 0.01), front]).astype(np.float32)
    u = np.arange(32)
    left, right = u < 15 - 2, u > 16 + 2
    plain = project_depth(pts, np.eye(4), K, (32, 24))
    assert np.any(np.isclose(plain[:, left], 4.0))
    filtered = project_depth(pts, np.eye(4), K, (32, 24), occlusion_window=5)
    assert np.all(np.isin(np.round(filtered[:, left], 5), [0.0, 2.0]))
    assert np.mean(np.isclose(filtered[:, left], 2.0)) > 0.2
    np.testing.assert_allclose(filtered[:, right], 4.0, atol=1e-6)


def test_gt_depth_through_reader_rectified_and_raw(tmp_path):
    W, H = 40, 30
    K = (35.0, 35.0, 19.5, 14.5)
    root = euroc_folder(tmp_path / "s", [1000], size=(W, H), K=K, dist=[-0.2, 0.05, 0, 0],
                        gt=(np.array([0, 2000]), np.tile(np.eye(4), (2, 1, 1))))
    pts = plane_points(2.5, 2.0, 0.02)
    (root / "mav0/pointcloud0").mkdir()
    trimesh.PointCloud(pts).export(root / "mav0/pointcloud0/data.ply")
    for rectify in (True, False):
        d = read_euroc(root, rectify=rectify)[0].depth
        assert d.shape == (H, W) and np.mean(d > 0) > 0.97
        np.testing.assert_allclose(d[d > 0], 2.5, atol=1e-5)
    assert read_euroc(root, gt_depth=False)[0].depth is None


def test_imu_per_frame(tmp_path, make_seq):
    seq = make_seq(n=4, imu=True)
    back = read_euroc(write_euroc(seq, tmp_path / "e"))
    for i in range(1, 4):
        f = back[i]
        assert np.all((f.imu[:, 0] > back.timestamps[i - 1]) & (f.imu[:, 0] <= f.timestamp))
        assert len(f.imu) in (6, 7)
    assert (tmp_path / "e/mav0/imu0/sensor.yaml").read_text().startswith("%YAML:1.0")


def test_missing_and_corrupt_files_raise_one_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="EuRoC: mav0/ not found"):
        read_euroc(tmp_path)
    root = euroc_folder(tmp_path / "s", [10, 20])
    mav = root / "mav0"
    (mav / "cam0" / "data" / "20.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"cam0/data/20.png \(listed in cam0/data.csv\)"):
        read_euroc(root)
    (mav / "cam0" / "data.csv").write_text("#timestamp [ns],filename\n10,10.png\nabc,x.png\n")
    with pytest.raises(ValueError, match="data.csv line 3"):
        read_euroc(root)
    (mav / "cam0" / "data.csv").write_text("#timestamp [ns],filename\n")
    with pytest.raises(ValueError, match="lists no images"):
        read_euroc(root)
    (mav / "cam0" / "data.csv").write_text("#timestamp [ns],filename\n10,10.png\n")
    yaml_text = (mav / "cam0" / "sensor.yaml").read_text()
    (mav / "cam0" / "sensor.yaml").write_text(yaml_text.replace("intrinsics:", "intrin:"))
    with pytest.raises(ValueError, match="sensor.yaml has no 'intrinsics'"):
        read_euroc(root)
    (mav / "cam0" / "sensor.yaml").write_text("T_BS: [1, 2\n  : :")
    with pytest.raises(ValueError, match="sensor.yaml is not valid YAML"):
        read_euroc(root)
    (mav / "cam0" / "sensor.yaml").unlink()
    with pytest.raises(FileNotFoundError, match="cam0/sensor.yaml not found"):
        read_euroc(root)
    (mav / "cam0" / "sensor.yaml").write_text(yaml_text)
    g = mav / "state_groundtruth_estimate0"
    g.mkdir()
    (g / "data.csv").write_text("#timestamp\n10,1,2,3,0,0,0,0\n")
    with pytest.raises(ValueError, match="invalid pose"):
        read_euroc(root)
    (g / "data.csv").write_text("#timestamp\n10,1,2,3,1,0,0,0\n")
    (mav / "pointcloud0").mkdir()
    (mav / "pointcloud0" / "data.ply").write_text("ply\nformat nonsense\n")
    seq = read_euroc(root)
    with pytest.raises(ValueError, match="cannot read point cloud .*data.ply"):
        seq[0]
    (mav / "cam0" / "data" / "10.png").write_bytes(b"\x89PNG broken")
    with pytest.raises(ValueError, match="cannot read image .*10.png"):
        read_euroc(root)


def test_intrinsics_float32_round_trip_of_writer(tmp_path, make_seq):
    seq = make_seq(n=2)
    seq.intrinsics = Intrinsics.create(458.654, 457.296, 367.215, 248.375, 32, 24)
    back = read_euroc(write_euroc(seq, tmp_path / "e"))
    np.testing.assert_array_equal(np.asarray(back.intrinsics.K), np.asarray(seq.intrinsics.K))
