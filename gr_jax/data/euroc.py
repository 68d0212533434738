"""EuRoC MAV (ASL folder layout): reader and writer.

Layout under `mav0/` (the root may be the sequence folder or `mav0` itself):
  cam0/data.csv        `#timestamp [ns],filename`; images in cam0/data/ (grayscale PNGs in the
                       real dataset, colour accepted; delivered as 3-channel RGB)
  cam0/sensor.yaml     T_BS (camera -> body, 4x4 row-major `data:`), resolution, intrinsics
                       [fu, fv, cu, cv], distortion_model radial-tangential,
                       distortion_coefficients [k1, k2, p1, p2]
  imu0/data.csv        `#timestamp [ns],w_RS_S_x..z [rad s^-1],a_RS_S_x..z [m s^-2]`
  imu0/sensor.yaml     T_BS of the IMU (identity in EuRoC: the IMU is the body frame)
  state_groundtruth_estimate0/data.csv   `#timestamp, p_RS_R_xyz, q_RS_wxyz, v_RS_R_xyz,
                       b_w_RS_S_xyz, b_a_RS_S_xyz`: body pose T_WB, quaternion w first
  pointcloud0/data.ply Leica scan in the ground-truth world frame (Vicon room sequences);
                       an optional pointcloud0/sensor.yaml `T_WR` maps it into that frame

Timestamps stay int64 nanoseconds (`timestamps_ns`) until converted to float64 seconds. Camera
poses are T_wc = T_WB(t) . T_BS with T_WB interpolated to each camera stamp (linear + SLERP
between ground-truth samples at most GT_MAX_GAP_S apart; NaN outside, `Frame.T_wc` None).
`sensor.yaml` files may start with OpenCV's `%YAML:1.0` line. With `rectify` (default) images
are undistorted with OpenCV (`initUndistortRectifyMap`, no stereo rotation) into the K of
`getOptimalNewCameraMatrix(alpha=0)` at the same size, and `intrinsics` / `distortion = None`
describe the rectified images. Ground-truth depth (`gt_depth`) is the point cloud projected
into the delivered camera with a z-buffer (nearest point per pixel, 0 where no point lands);
with `occlusion_filter` (default) a pixel more than 10 % farther than the nearest point within
its 5x5 window is dropped too, since in a sparse cloud it is background seen through the gaps
between foreground points (true depth edges lose a 2-pixel band of background).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import trimesh
from tqdm import tqdm

from gr_jax.data.files import (
    load_yaml,
    parse_floats,
    read_image,
    read_ns_csv,
    remap,
    require_file,
    undistort_maps,
    write_image,
    yaml_array,
)
from gr_jax.data.sequence import Frame, Sequence, StampedSequence
from gr_jax.geometry.camera import Intrinsics, intrinsics_numpy
from gr_jax.geometry.poses_np import interpolate_poses, invert_poses, pose_from_quat, quat_from_pose

FMT = "EuRoC"
GT_MAX_GAP_S = 0.2
NEAR_M = 1e-3
OCCLUSION_WINDOW_PX = 5
OCCLUSION_REL_TOL = 0.1
# Nominal ADIS16448 noise of EuRoC's imu0/sensor.yaml, written when nothing better is known.
EUROC_IMU_NOISE = {
    "gyroscope_noise_density": 1.6968e-04,
    "gyroscope_random_walk": 1.9393e-05,
    "accelerometer_noise_density": 2.0e-03,
    "accelerometer_random_walk": 3.0e-03,
}


def _mav_dir(root: Path) -> Path:
    if (root / "mav0").is_dir():
        return root / "mav0"
    if root.name == "mav0" and root.is_dir():
        return root
    raise FileNotFoundError(f"{FMT}: mav0/ not found in {root}")


def distort_radtan(x: np.ndarray, y: np.ndarray, dist: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Normalised coordinates -> distorted ones (OpenCV radtan, k1 k2 p1 p2 [k3])."""
    k1, k2, p1, p2 = dist[:4]
    k3 = dist[4] if len(dist) > 4 else 0.0
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def project_depth(points_w: np.ndarray, T_wc: np.ndarray, K: np.ndarray, size: tuple[int, int],
                  dist: np.ndarray | None = None, max_r2: float = np.inf,
                  occlusion_window: int = 0) -> np.ndarray:
    """Z-buffer depth [H, W] float32 of world points [P, 3] seen by camera T_wc (0 = no point).

    Each point lands on its nearest pixel (centres at integer coordinates); with `dist` the
    radtan model is applied first, to points with normalised r^2 <= max_r2 (beyond the image,
    where the polynomial folds back). With occlusion_window > 0, a pixel whose depth exceeds
    the minimum of its window by more than OCCLUSION_REL_TOL is dropped: in a sparse cloud it
    is a background point seen through a gap between the foreground points.
    """
    W, H = size
    T_cw = invert_poses(T_wc).astype(np.float32)
    # Coordinate-major [3, P] elementwise arithmetic: several times faster than strided [P, 3]
    # columns or a BLAS call; a Fortran-ordered points_w (as `gt_points`) is used without copy.
    px, py, pz = np.ascontiguousarray(np.asarray(points_w, np.float32).T)
    R, t = T_cw[:3, :3], T_cw[:3, 3]
    z = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz + t[2]
    front = np.flatnonzero(z > NEAR_M)
    px, py, pz, z = px[front], py[front], pz[front], z[front]
    x = (R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz + t[0]) / z
    y = (R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz + t[1]) / z
    in_model = None
    if dist is not None:
        in_model = x * x + y * y <= max_r2
        x, y = distort_radtan(x, y, dist)
    u = np.rint(K[0, 0] * x + K[0, 2])
    v = np.rint(K[1, 1] * y + K[1, 2])
    ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    if in_model is not None:
        ok &= in_model
    sel = np.flatnonzero(ok)
    idx = (v[sel] * W + u[sel]).astype(np.intp)
    buf = np.full(H * W, np.inf, np.float32)
    np.minimum.at(buf, idx, z[sel])
    buf = buf.reshape(H, W)
    if occlusion_window > 0:
        local_min = cv2.erode(buf, np.ones((occlusion_window, occlusion_window), np.uint8),
                              borderType=cv2.BORDER_REPLICATE)
        buf[buf > local_min * (1.0 + OCCLUSION_REL_TOL)] = np.inf
    buf[~np.isfinite(buf)] = 0.0
    return buf


def _read_camera(cam_dir: Path) -> dict:
    path = require_file(cam_dir.parent, f"{cam_dir.name}/sensor.yaml", FMT)
    y = load_yaml(path, FMT)
    model = str(y.get("distortion_model", "radial-tangential")).lower()
    if model not in ("radial-tangential", "radtan", "plumb_bob", "none"):
        raise ValueError(f"{FMT}: {path}: unsupported distortion_model {model!r}")
    if str(y.get("camera_model", "pinhole")).lower() != "pinhole":
        raise ValueError(f"{FMT}: {path}: only camera_model pinhole is supported")
    fu, fv, cu, cv = yaml_array(y, "intrinsics", (4,), path, FMT)
    res = yaml_array(y, "resolution", (2,), path, FMT).astype(int)
    dist = None
    if model != "none" and "distortion_coefficients" in y:
        dist = yaml_array(y, "distortion_coefficients", (-1,), path, FMT)
        if len(dist) not in (4, 5):
            raise ValueError(f"{FMT}: {path}: distortion_coefficients must have 4 or 5 values")
    return {
        "T_BS": yaml_array(y, "T_BS", (4, 4), path, FMT),
        "K": np.array([[fu, 0, cu], [0, fv, cv], [0, 0, 1]]),
        "size": (int(res[0]), int(res[1])),
        "dist": dist if dist is not None and np.any(dist) else None,
    }


class EuRoCSequence(StampedSequence):
    """A EuRoC ASL folder; images (and the point cloud, for depth) load lazily."""

    def __init__(self, root, *, cam: str = "cam0", rectify: bool = True, gt_depth: bool = True,
                 occlusion_filter: bool = True):
        root = Path(root)
        if not root.is_dir():
            raise FileNotFoundError(f"{FMT}: {root} is not a folder")
        mav = _mav_dir(root)
        self.name = (root.parent.name if root.name == "mav0" else root.name) or "euroc"
        cam_dir = mav / cam
        ns, rows = read_ns_csv(require_file(mav, f"{cam}/data.csv", FMT), FMT, 2)
        if not len(ns):
            raise ValueError(f"{FMT}: {cam}/data.csv in {mav} lists no images")
        order = np.argsort(ns, kind="stable")
        ns = ns[order]
        if np.any(np.diff(ns) == 0):
            raise ValueError(f"{FMT}: {cam}/data.csv in {mav} repeats a timestamp")
        self._files = [cam_dir / "data" / rows[k][0] for k in order]
        for f in self._files:
            if not f.is_file():
                raise FileNotFoundError(f"{FMT}: {cam}/data/{f.name} (listed in {cam}/data.csv) "
                                        f"not found in {mav}")
        self.timestamps_ns = ns
        self._t = ns.astype(np.float64) * 1e-9

        camera = _read_camera(cam_dir)
        size = camera["size"]
        first = read_image(self._files[0], FMT)
        if (first.shape[1], first.shape[0]) != size:
            raise ValueError(f"{FMT}: {self._files[0]} is {first.shape[1]}x{first.shape[0]}, "
                             f"{cam}/sensor.yaml says {size[0]}x{size[1]}")
        K, dist = camera["K"], camera["dist"]
        self._maps = None
        if rectify and (setup := undistort_maps(K, dist, size)) is not None:
            K, self._maps = setup
            dist = None
        self._K = K
        self.intrinsics = Intrinsics.from_matrix(K, *size)
        self.distortion = dist
        self._max_r2 = np.inf
        if dist is not None:
            W, H = size
            corners = np.array([[0, 0], [W - 1, 0], [0, H - 1], [W - 1, H - 1]], np.float64)
            und = cv2.undistortPoints(corners[:, None], K, dist).reshape(-1, 2)
            self._max_r2 = 1.1 * float(np.max(np.sum(und**2, axis=1)))

        T_BS = camera["T_BS"]
        T_BS_imu = np.eye(4)
        if (mav / "imu0" / "sensor.yaml").is_file():
            path = mav / "imu0" / "sensor.yaml"
            T_BS_imu = yaml_array(load_yaml(path, FMT), "T_BS", (4, 4), path, FMT)
        self._T_cam_imu = invert_poses(T_BS) @ T_BS_imu
        self._imu = None
        if (mav / "imu0" / "data.csv").is_file():
            path = mav / "imu0" / "data.csv"
            ins, irows = read_ns_csv(path, FMT, 7)
            vals = parse_floats(irows, path, FMT)
            o = np.argsort(ins, kind="stable")
            self._imu = np.concatenate([ins[o, None] * 1e-9, vals[o]], axis=1)

        self._gt = None
        self._poses = None
        if (mav / "state_groundtruth_estimate0" / "data.csv").is_file():
            path = mav / "state_groundtruth_estimate0" / "data.csv"
            gns, grows = read_ns_csv(path, FMT, 8)
            if not len(gns):
                raise ValueError(f"{FMT}: {path} holds no poses")
            vals = parse_floats(grows, path, FMT)
            gns, idx = np.unique(gns, return_index=True)
            vals = vals[idx]
            bad = ~np.isfinite(vals).all(1) | (np.linalg.norm(vals[:, 3:7], axis=1) < 1e-9)
            if bad.any():
                raise ValueError(f"{FMT}: {path} holds an invalid pose at ns "
                                 f"{gns[np.argmax(bad)]} (a non-finite value or a zero "
                                 "quaternion); fix or delete that line")
            T_WB = pose_from_quat(vals[:, :3], vals[:, 3:7], "wxyz")
            self._gt = (gns.astype(np.float64) * 1e-9, T_WB @ T_BS)
            ref = min(ns[0], gns[0])  # relative stamps keep ns precision in float64
            self._poses = interpolate_poses((ns - ref) * 1e-9, (gns - ref) * 1e-9, T_WB,
                                            GT_MAX_GAP_S) @ T_BS

        self._cloud_path = mav / "pointcloud0" / "data.ply"
        self._gt_depth = bool(gt_depth) and self._cloud_path.is_file()
        self._window = OCCLUSION_WINDOW_PX if occlusion_filter else 0
        self._points = None


    @property
    def gt_trajectory(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Camera poses at every ground-truth sample: (stamps [K], T_wc [K, 4, 4]), or None."""
        return self._gt

    @property
    def imu(self) -> np.ndarray | None:
        return self._imu

    @property
    def T_cam_imu(self) -> np.ndarray:
        return self._T_cam_imu

    @property
    def gt_points(self) -> np.ndarray | None:
        """The pointcloud0 scan in the world frame, [P, 3] float32 (loaded on first use)."""
        if self._points is None and self._cloud_path.is_file():
            try:
                cloud = trimesh.load(self._cloud_path, process=False)
                pts = np.asarray(cloud.vertices, np.float64)
            except Exception as e:  # trimesh raises many types on a bad file
                raise ValueError(f"{FMT}: cannot read point cloud {self._cloud_path}: {e}"
                                 ) from None
            if pts.ndim != 2 or pts.shape[1] != 3 or not len(pts):
                raise ValueError(f"{FMT}: point cloud {self._cloud_path} holds no points")
            yaml_path = self._cloud_path.parent / "sensor.yaml"
            if yaml_path.is_file() and "T_WR" in (y := load_yaml(yaml_path, FMT)):
                T_WR = yaml_array(y, "T_WR", (4, 4), yaml_path, FMT)
                pts = pts @ T_WR[:3, :3].T + T_WR[:3, 3]
            self._points = np.ascontiguousarray(pts.T, np.float32).T
        return self._points

    def load_frame(self, i: int) -> Frame:
        W, H = self.intrinsics.size
        rgb = read_image(self._files[i], FMT)
        if rgb.shape[:2] != (H, W):
            raise ValueError(f"{FMT}: {self._files[i]} is {rgb.shape[1]}x{rgb.shape[0]}, "
                             f"sensor.yaml says {W}x{H}; every image must have that size")
        if self._maps is not None:
            rgb = remap(rgb, self._maps)
        T = None
        if self._poses is not None and np.all(np.isfinite(self._poses[i])):
            T = self._poses[i]
        depth = None
        if self._gt_depth and T is not None:
            depth = project_depth(self.gt_points, T, self._K, (W, H), self.distortion,
                                  self._max_r2, self._window)
        t0 = self._t[i - 1] if i > 0 else -np.inf
        return Frame(timestamp=float(self._t[i]), rgb=rgb, depth=depth, T_wc=T,
                     imu=self.imu_between(t0, self._t[i]))


def read_euroc(root, *, cam: str = "cam0", rectify: bool = True, gt_depth: bool = True,
               occlusion_filter: bool = True) -> EuRoCSequence:
    """Open a EuRoC ASL folder (see the module docstring)."""
    return EuRoCSequence(root, cam=cam, rectify=rectify, gt_depth=gt_depth,
                         occlusion_filter=occlusion_filter)


def _matrix_yaml(T: np.ndarray) -> str:
    rows = [", ".join(repr(float(v)) for v in r) for r in np.asarray(T, np.float64)]
    return "  cols: 4\n  rows: 4\n  data: [" + ",\n         ".join(rows) + "]\n"


def _rate(t: np.ndarray) -> float:
    return float(np.round(1.0 / np.median(np.diff(t)))) if len(t) > 1 else 0.0


def write_euroc(seq: Sequence, out_dir, *, color: bool = False, n_points: int = 2_000_000,
                imu_noise: dict | None = None, seed: int = 0, progress: bool = False) -> Path:
    """Write `seq` as a EuRoC ASL folder (`out_dir/mav0`); returns out_dir.

    Images are grayscale PNGs as in the real dataset unless `color`. The body frame is the IMU
    frame: cam0 T_BS = inv(seq.T_cam_imu) (identity without one). Ground truth holds body poses
    T_WB = T_wc . inv(T_BS) at the camera stamps, velocities by finite differences and zero
    biases. With `seq.gt_mesh`, pointcloud0/data.ply holds n_points sampled from it (seeded).
    IMU noise densities are EuRoC's nominal ones unless `imu_noise` gives them. cam0/data.csv
    is written last, so an interrupted export is never read as complete.
    """
    out = Path(out_dir)
    mav = out / "mav0"
    t = np.asarray(seq.timestamps, np.float64)
    if not len(t):
        raise ValueError(f"write_euroc: sequence {seq.name} is empty")
    ns = getattr(seq, "timestamps_ns", None)
    ns = np.round(t * 1e9).astype(np.int64) if ns is None else np.asarray(ns, np.int64)
    if np.any(np.diff(ns) <= 0):
        raise ValueError(f"write_euroc: {seq.name} timestamps are not strictly increasing in ns")
    for f in ("cam0/data.csv", "imu0/data.csv", "state_groundtruth_estimate0/data.csv",
              "pointcloud0/data.ply"):
        (mav / f).unlink(missing_ok=True)
    (mav / "cam0" / "data").mkdir(parents=True, exist_ok=True)
    T_BS = np.eye(4) if seq.T_cam_imu is None else invert_poses(seq.T_cam_imu)

    lines, frame_poses = [], []
    for i in tqdm(range(len(seq)), desc=f"EuRoC {seq.name}", disable=not progress):
        f = seq[i]
        write_image(mav / "cam0" / "data" / f"{ns[i]}.png", f.rgb, gray=not color)
        lines.append(f"{ns[i]},{ns[i]}.png\n")
        frame_poses.append(np.full((4, 4), np.nan) if f.T_wc is None else f.T_wc)

    K = intrinsics_numpy(seq.intrinsics)
    dist = np.zeros(4) if seq.distortion is None else np.asarray(seq.distortion, np.float64)
    W, H = seq.intrinsics.size
    intr = ", ".join(str(np.float32(v)) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    (mav / "cam0" / "sensor.yaml").write_text(
        "%YAML:1.0\n# Written by gr_jax in the EuRoC ASL layout.\nsensor_type: camera\n"
        f"comment: gr_jax export of {seq.name}\n\n# Sensor extrinsics wrt. the body-frame.\n"
        f"T_BS:\n{_matrix_yaml(T_BS)}\nrate_hz: {_rate(t):g}\nresolution: [{W}, {H}]\n"
        f"camera_model: pinhole\nintrinsics: [{intr}] #fu, fv, cu, cv\n"
        "distortion_model: radial-tangential\n"
        f"distortion_coefficients: [{', '.join(repr(float(v)) for v in dist)}]\n")

    if seq.imu is not None and len(seq.imu):
        imu = np.asarray(seq.imu, np.float64)
        (mav / "imu0").mkdir(parents=True, exist_ok=True)
        noise = {**EUROC_IMU_NOISE, **(imu_noise or {})}
        (mav / "imu0" / "sensor.yaml").write_text(
            "%YAML:1.0\nsensor_type: imu\ncomment: gr_jax export (body frame = IMU frame)\n\n"
            f"T_BS:\n{_matrix_yaml(np.eye(4))}rate_hz: {_rate(imu[:, 0]):g}\n\n"
            + "".join(f"{k}: {v!r}\n" for k, v in noise.items()))
        ins = np.round(imu[:, 0] * 1e9).astype(np.int64)
        rows = [f"{n}," + ",".join(repr(float(v)) for v in r) + "\n"
                for n, r in zip(ins, imu[:, 1:7], strict=True)]
        (mav / "imu0" / "data.csv").write_text(
            "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
            "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n" + "".join(rows))

    poses = np.asarray(seq.gt_poses if seq.gt_poses is not None else np.stack(frame_poses),
                       np.float64)
    ok = np.all(np.isfinite(poses), axis=(1, 2))
    if ok.any():
        T_WB = poses[ok] @ invert_poses(T_BS)
        p, q = quat_from_pose(T_WB, "wxyz")
        vel = np.gradient(p, t[ok], axis=0) if ok.sum() > 1 else np.zeros_like(p)
        rows = [f"{n}," + ",".join(repr(float(v)) for v in (*pp, *qq, *vv)) + ",0,0,0,0,0,0\n"
                for n, pp, qq, vv in zip(ns[ok], p, q, vel, strict=True)]
        d = mav / "state_groundtruth_estimate0"
        d.mkdir(parents=True, exist_ok=True)
        (d / "data.csv").write_text(
            "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
            "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
            "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
            "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n" + "".join(rows))

    if seq.gt_mesh is not None:
        pts, _ = trimesh.sample.sample_surface(seq.gt_mesh, int(n_points), seed=seed)
        (mav / "pointcloud0").mkdir(parents=True, exist_ok=True)
        trimesh.PointCloud(pts).export(mav / "pointcloud0" / "data.ply")
    (mav / "cam0" / "data.csv").write_text("#timestamp [ns],filename\n" + "".join(lines))
    return out
