"""TUM RGB-D benchmark: reader and writer.

Layout (cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats):
  rgb.txt, depth.txt   `timestamp filename` (paths relative to the folder), `#` comment lines
  groundtruth.txt      `timestamp tx ty tz qx qy qz qw` (T_wc, quaternion x y z w), ~100 Hz
  rgb/, depth/         8-bit colour PNGs; 16-bit depth PNGs, metres x 5000, 0 = invalid
  calibration.txt      optional, a gr_jax addition: one line `fx fy cx cy [k1 k2 p1 p2 [k3]]`
                       (OpenCV radtan order, `#` comments allowed). `write_tum` writes it so an
                       exported sequence reads back with its exact intrinsics.

Frames are the rgb stamps matched to a depth stamp (when depth.txt exists) by `associate.py`'s
greedy unique nearest matching with |dt| < max_time_diff; rgb images without a depth match are
dropped, as associate.py drops them, unless `drop_unmatched=False` (what `gr-jax run` and
`refine` use, so they number frames as `gr-jax slam` does): then every rgb.txt image is a frame
and those without a match have no depth. Ground truth is matched to the frames the same way
(default) or, with `interpolate_gt`, interpolated to the rgb stamp (linear translation + SLERP
between samples at most 2 * max_time_diff apart). Frames without ground truth keep a NaN row in
`gt_poses` and `Frame.T_wc = None`; `gt_trajectory` holds every ground-truth sample.

Intrinsics, first found: the `intrinsics` / `distortion` arguments, calibration.txt, the
published Freiburg 1/2/3 calibration chosen by folder name (`freiburg1`, `fr2`, ...), else the
ROS default 525/525/319.5/239.5 (with a warning); the published ones are for 640x480 and are
rescaled to the image size. With `undistort` (default) distorted images (fr1, fr2) are
undistorted with OpenCV (colour bilinear, depth nearest) into the K of
`getOptimalNewCameraMatrix(alpha=0)` and `distortion` is None; without it the raw images and the
coefficients are delivered.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gr_jax.data.files import (
    associate,
    parse_floats,
    read_calibration,
    read_depth,
    read_image,
    read_stamped_table,
    remap,
    require_file,
    undistort_maps,
    write_depth,
    write_image,
)
from gr_jax.data.sequence import Frame, Sequence, StampedSequence
from gr_jax.geometry.camera import Intrinsics, intrinsics_numpy, rescale
from gr_jax.geometry.poses_np import interpolate_poses, pose_from_quat, quat_from_pose

FMT = "TUM"
# Published calibration of the Freiburg Kinects (fx, fy, cx, cy), (k1, k2, p1, p2, k3), 640x480.
FREIBURG = {
    1: ((517.306408, 516.469215, 318.643040, 255.313989),
        (0.262383, -0.953104, -0.005358, 0.002628, 1.163314)),
    2: ((520.908620, 521.007327, 325.141442, 249.701764),
        (0.231222, -0.784899, -0.003257, -0.000105, 0.917205)),
    3: ((535.4, 539.2, 320.1, 247.6), None),
}
ROS_DEFAULT = (525.0, 525.0, 319.5, 239.5)
CALIB_SIZE = (640, 480)


def _check_files(root: Path, files: list[str], listed_in: str) -> None:
    for f in files:
        if not (root / f).is_file():
            raise FileNotFoundError(f"{FMT}: {f} (listed in {listed_in}) not found in {root}")


def _intrinsics(root: Path, size: tuple[int, int], intrinsics: Intrinsics | None,
                distortion) -> tuple[np.ndarray, np.ndarray | None]:
    """K [3, 3] float64 and distortion (or None) of the raw images, by the module's priority."""
    if intrinsics is not None:
        if tuple(intrinsics.size) != size:
            raise ValueError(f"{FMT}: intrinsics are for {intrinsics.size}, images in {root} "
                             f"are {size}")
        K, dist = intrinsics_numpy(intrinsics), None
    elif (root / "calibration.txt").is_file():
        params, dist = read_calibration(root / "calibration.txt", FMT,
                                        "the Freiburg / ROS default intrinsics")
        K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1]])
    else:
        m = re.search(r"(?:freiburg|fr)([123])(?![0-9])", root.resolve().name)
        if m:
            params, dist = FREIBURG[int(m.group(1))]
        else:
            params, dist = ROS_DEFAULT, None
        intr = rescale(Intrinsics.create(*params, *CALIB_SIZE), size)
        if not m:
            got = ", ".join(f"{float(v):g}" for v in (intr.fx, intr.fy, intr.cx, intr.cy))
            warnings.warn(f"{FMT}: no calibration.txt and no freiburg1/2/3 in the name of "
                          f"{root}; using the ROS default intrinsics {ROS_DEFAULT} (for "
                          f"640x480), at {size[0]}x{size[1]} fx, fy, cx, cy = {got}; write the "
                          f"camera's 'fx fy cx cy [k1 k2 p1 p2 [k3]]' into "
                          f"{root / 'calibration.txt'}", stacklevel=3)
        K = intrinsics_numpy(intr)
    if distortion is not None:
        dist = distortion
    dist = None if dist is None else np.asarray(dist, np.float64)
    return K, dist


def read_trajectory(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A TUM `timestamp tx ty tz qx qy qz qw` file (groundtruth.txt or an estimate) ->
    (stamps [K] sorted, T_wc [K, 4, 4])."""
    t, rows = read_stamped_table(path, FMT, 8, "timestamp tx ty tz qx qy qz qw")
    if not len(t):
        raise ValueError(f"{FMT}: {path} holds no poses")
    vals = parse_floats(rows, path, FMT)
    norms = np.linalg.norm(vals[:, 3:7], axis=1)
    if not np.all(np.isfinite(vals)) or np.any(norms < 1e-9):
        bad = int(np.flatnonzero(~np.isfinite(vals).all(1) | (norms < 1e-9))[0])
        raise ValueError(f"{FMT}: {path}: invalid pose at t={t[bad]:.6f} (a non-finite value "
                         "or a zero quaternion); fix or delete that line")
    return t, pose_from_quat(vals[:, :3], vals[:, 3:7], "xyzw")


class TUMSequence(StampedSequence):
    """A TUM RGB-D folder; images load lazily in `load_frame`."""

    def __init__(self, root, *, max_time_diff: float = 0.02, depth_scale: float = 5000.0,
                 interpolate_gt: bool = False, intrinsics: Intrinsics | None = None,
                 distortion=None, undistort: bool = True, use_depth: bool = True,
                 drop_unmatched: bool = True):
        root = Path(root)
        if not root.is_dir():
            raise FileNotFoundError(f"{FMT}: {root} is not a folder")
        self.root, self.name, self.depth_scale = root, root.name, float(depth_scale)
        t, rows = read_stamped_table(require_file(root, "rgb.txt", FMT), FMT, 2,
                                     "timestamp filename")
        if not len(t):
            raise ValueError(f"{FMT}: rgb.txt in {root} lists no images")
        if t.max() > 1e11:  # past the year 5000 in seconds: EuRoC-style nanoseconds
            raise ValueError(f"{FMT}: rgb.txt in {root} has stamps like {t.max():.6g}, which "
                             "look like nanoseconds; TUM stamps are seconds (divide by 1e9)")
        rgb = [r[0] for r in rows]
        depth = None
        if use_depth and (root / "depth.txt").is_file():
            t_d, d_rows = read_stamped_table(root / "depth.txt", FMT, 2, "timestamp filename")
            i, j = associate(t, t_d, max_time_diff)
            if not len(i) and drop_unmatched:
                raise ValueError(f"{FMT}: no stamp of rgb.txt has a depth.txt stamp within "
                                 f"{max_time_diff} s in {root}")
            if len(i) < len(t) and drop_unmatched:
                warnings.warn(f"{FMT}: {len(t) - len(i)} of {len(t)} rgb.txt images have no "
                              f"depth.txt stamp within {max_time_diff} s and are left out",
                              stacklevel=2)
            if drop_unmatched:
                t, rgb, depth = t[i], [rgb[k] for k in i], [d_rows[k][0] for k in j]
            else:
                depth = [None] * len(t)
                for k, m in zip(i.tolist(), j.tolist(), strict=True):
                    depth[k] = d_rows[m][0]
            _check_files(root, [d for d in depth if d is not None], "depth.txt")
        _check_files(root, rgb, "rgb.txt")
        self._t, self._rgb, self._depth = t, rgb, depth

        self._gt = None
        self._poses = None
        if (root / "groundtruth.txt").is_file():
            self._gt = read_trajectory(root / "groundtruth.txt")
            t_gt, T_gt = self._gt
            if interpolate_gt:
                self._poses = interpolate_poses(t, t_gt, T_gt, 2.0 * max_time_diff)
            else:
                i, j = associate(t, t_gt, max_time_diff)
                self._poses = np.full((len(t), 4, 4), np.nan)
                self._poses[i] = T_gt[j]

        first = read_image(root / rgb[0], FMT)
        size = (first.shape[1], first.shape[0])
        K, dist = _intrinsics(root, size, intrinsics, distortion)
        self._maps = None
        if undistort and (setup := undistort_maps(K, dist, size)) is not None:
            K, self._maps = setup
            dist = None
        self.intrinsics = Intrinsics.from_matrix(K, *size)
        self.distortion = None if dist is None or not np.any(dist) else dist


    @property
    def gt_trajectory(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Every groundtruth.txt sample: (stamps [K], T_wc [K, 4, 4]), or None."""
        return self._gt

    def load_frame(self, i: int) -> Frame:
        W, H = self.intrinsics.size
        rgb = read_image(self.root / self._rgb[i], FMT)
        if rgb.shape[:2] != (H, W):
            raise ValueError(f"{FMT}: {self.root / self._rgb[i]} is {rgb.shape[1]}x"
                             f"{rgb.shape[0]}, the sequence's first image is {W}x{H}; every "
                             "image of a sequence must have one size")
        depth = None
        if self._depth is not None and self._depth[i] is not None:
            depth = read_depth(self.root / self._depth[i], FMT, self.depth_scale)
            if depth.shape != (H, W):
                raise ValueError(f"{FMT}: {self.root / self._depth[i]} is {depth.shape[1]}x"
                                 f"{depth.shape[0]}, the colour images are {W}x{H}; depth must "
                                 "be registered to them at the same size")
        if self._maps is not None:
            rgb = remap(rgb, self._maps)
            depth = None if depth is None else remap(depth, self._maps, nearest=True)
        T = None
        if self._poses is not None and np.all(np.isfinite(self._poses[i])):
            T = self._poses[i]
        return Frame(timestamp=float(self._t[i]), rgb=rgb, depth=depth, T_wc=T)


def read_tum(root, *, max_time_diff: float = 0.02, depth_scale: float = 5000.0,
             interpolate_gt: bool = False, intrinsics: Intrinsics | None = None,
             distortion=None, undistort: bool = True, use_depth: bool = True,
             drop_unmatched: bool = True) -> TUMSequence:
    """Open a TUM RGB-D folder (see the module docstring for matching and intrinsics).
    use_depth=False ignores depth.txt: every rgb.txt image is a frame (monocular input).
    drop_unmatched=False keeps every rgb.txt image too, with depth where one matches."""
    return TUMSequence(root, max_time_diff=max_time_diff, depth_scale=depth_scale,
                       interpolate_gt=interpolate_gt, intrinsics=intrinsics,
                       distortion=distortion, undistort=undistort, use_depth=use_depth,
                       drop_unmatched=drop_unmatched)


def _header(kind: str, name: str, columns: str) -> str:
    return f"# {kind}\n# file: 'gr_jax export of {name}'\n# {columns}\n"


def write_tum(seq: Sequence, out_dir, *, depth_scale: float = 5000.0,
              progress: bool = False) -> Path:
    """Write `seq` as a TUM RGB-D folder (+ calibration.txt); returns the folder.

    The index files are written last, so an interrupted export has no rgb.txt and is never
    read as complete. Depth beyond 65535 / depth_scale metres is written as 0 (invalid).
    """
    out = Path(out_dir)
    t = np.asarray(seq.timestamps, np.float64)
    if not len(t):
        raise ValueError(f"write_tum: sequence {seq.name} is empty")
    stamps = [f"{v:.6f}" for v in t]
    if len(set(stamps)) != len(stamps):
        raise ValueError(f"write_tum: {seq.name} has timestamps closer than 1 us")
    for f in ("rgb.txt", "depth.txt", "groundtruth.txt", "calibration.txt"):
        (out / f).unlink(missing_ok=True)
    (out / "rgb").mkdir(parents=True, exist_ok=True)
    rgb_lines, depth_lines, frame_poses = [], [], []
    for i in tqdm(range(len(seq)), desc=f"TUM {seq.name}", disable=not progress):
        f = seq[i]
        write_image(out / "rgb" / f"{stamps[i]}.png", f.rgb)
        rgb_lines.append(f"{stamps[i]} rgb/{stamps[i]}.png\n")
        if f.depth is not None:
            (out / "depth").mkdir(exist_ok=True)
            write_depth(out / "depth" / f"{stamps[i]}.png", f.depth, depth_scale)
            depth_lines.append(f"{stamps[i]} depth/{stamps[i]}.png\n")
        frame_poses.append(np.full((4, 4), np.nan) if f.T_wc is None else f.T_wc)

    K = intrinsics_numpy(seq.intrinsics)
    calib = [str(np.float32(v)) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2])]
    if seq.distortion is not None and np.any(seq.distortion):
        calib += [repr(float(v)) for v in np.asarray(seq.distortion, np.float64).ravel()]
    (out / "calibration.txt").write_text("# fx fy cx cy [k1 k2 p1 p2 [k3]] (gr_jax)\n"
                                         + " ".join(calib) + "\n")
    poses = seq.gt_poses if seq.gt_poses is not None else np.stack(frame_poses)
    ok = np.all(np.isfinite(np.asarray(poses, np.float64)), axis=(1, 2))
    if ok.any():
        trans, q = quat_from_pose(np.asarray(poses, np.float64)[ok], "xyzw")
        rows = [f"{s} " + " ".join(f"{v:.9f}" for v in (*p, *qq)) + "\n"
                for s, p, qq in zip(np.array(stamps)[ok], trans, q, strict=True)]
        (out / "groundtruth.txt").write_text(
            _header("ground truth trajectory", seq.name, "timestamp tx ty tz qx qy qz qw")
            + "".join(rows))
    if depth_lines:
        (out / "depth.txt").write_text(
            _header("depth maps", seq.name, "timestamp filename") + "".join(depth_lines))
    (out / "rgb.txt").write_text(
        _header("color images", seq.name, "timestamp filename") + "".join(rgb_lines))
    return out
