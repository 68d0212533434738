"""The one `Sequence` interface every data source implements.

A frame carries its timestamp (float64 seconds), RGB (float32 HWC in [0, 1]), optional
ground-truth z-depth (float32 metres, 0 = invalid), optional ground-truth pose T_wc (4x4
float64) and the IMU samples since the previous frame (`[N, 7]`: t, gyro xyz rad/s, accel xyz
m/s^2, in the IMU/body frame). Readers load frames lazily.
"""

from __future__ import annotations

import abc
import dataclasses
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gr_jax.geometry.camera import Intrinsics


def cache_dir() -> Path:
    """Where generated data lives: $GR_JAX_CACHE, else ~/.cache/gr_jax."""
    root = os.environ.get("GR_JAX_CACHE") or os.path.join(Path.home(), ".cache", "gr_jax")
    return Path(root)


@dataclasses.dataclass
class Frame:
    timestamp: float
    rgb: np.ndarray
    depth: np.ndarray | None = None
    T_wc: np.ndarray | None = None
    imu: np.ndarray | None = None


class Sequence(abc.ABC):
    """A time-ordered camera sequence with optional ground truth.

    Subclasses set `name`, `intrinsics` (of the delivered, undistorted images), `distortion`
    (None once images are rectified) and implement `__len__`, `timestamps`, `load_frame`.
    Optional: `gt_poses` ([N, 4, 4] or None), `imu` (all samples [M, 7] or None),
    `T_cam_imu` (4x4 extrinsic, camera <- IMU, or None), `gt_mesh` (trimesh.Trimesh or None),
    `gt_points` (a ground-truth scan, [P, 3] world points, or None), `gt_trajectory` (camera
    poses at every ground-truth sample: (stamps [K], T_wc [K, 4, 4]), or None).
    """

    name: str = "sequence"
    intrinsics: Intrinsics
    distortion: np.ndarray | None = None

    @abc.abstractmethod
    def __len__(self) -> int: ...

    @property
    @abc.abstractmethod
    def timestamps(self) -> np.ndarray:
        """[N] float64 seconds."""

    @abc.abstractmethod
    def load_frame(self, i: int) -> Frame: ...

    @property
    def gt_poses(self) -> np.ndarray | None:
        return None

    @property
    def imu(self) -> np.ndarray | None:
        return None

    @property
    def T_cam_imu(self) -> np.ndarray | None:
        return None

    @property
    def gt_mesh(self):
        return None

    @property
    def gt_points(self) -> np.ndarray | None:
        return None

    @property
    def gt_trajectory(self) -> tuple[np.ndarray, np.ndarray] | None:
        return None

    def __getitem__(self, i: int) -> Frame:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"{self.name}: frame {i} out of range for {n} frames")
        return self.load_frame(i % n)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self.load_frame(i)

    def imu_between(self, t0: float, t1: float) -> np.ndarray | None:
        """IMU samples with t0 < t <= t1, or None without an IMU."""
        imu = self.imu
        if imu is None:
            return None
        m = (imu[:, 0] > t0) & (imu[:, 0] <= t1)
        return imu[m]


class StampedSequence(Sequence):
    """A sequence whose stamps [N] and GT poses [N, 4, 4] (or None) are arrays `_t`, `_poses`."""

    _t: np.ndarray
    _poses: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self._t)

    @property
    def timestamps(self) -> np.ndarray:
        return self._t

    @property
    def gt_poses(self) -> np.ndarray | None:
        return self._poses


class InMemorySequence(StampedSequence):
    """A sequence held in arrays (tests, synthetic clips, exported results)."""

    def __init__(self, name: str, intrinsics: Intrinsics, timestamps, rgb, depth=None,
                 poses=None, imu=None, T_cam_imu=None, mesh=None, distortion=None):
        self.name = name
        self.intrinsics = intrinsics
        self.distortion = distortion
        self._t = np.asarray(timestamps, np.float64)
        self._rgb = rgb
        self._depth = depth
        self._poses = None if poses is None else np.asarray(poses, np.float64)
        self._imu = None if imu is None else np.asarray(imu, np.float64)
        self._T_cam_imu = T_cam_imu
        self._mesh = mesh
        n = len(self._t)
        for label, arr in (("rgb", rgb), ("depth", depth), ("poses", poses)):
            if arr is not None and len(arr) != n:
                raise ValueError(f"{name}: {label} has {len(arr)} entries for {n} timestamps")


    @property
    def imu(self):
        return self._imu

    @property
    def T_cam_imu(self):
        return self._T_cam_imu

    @property
    def gt_mesh(self):
        return self._mesh

    def load_frame(self, i: int) -> Frame:
        t0 = self._t[i - 1] if i > 0 else -np.inf
        return Frame(
            timestamp=float(self._t[i]),
            rgb=np.asarray(self._rgb[i], np.float32),
            depth=None if self._depth is None else np.asarray(self._depth[i], np.float32),
            T_wc=None if self._poses is None else self._poses[i],
            imu=self.imu_between(t0, self._t[i]),
        )


class SliceSequence(Sequence):
    """Frames start:stop:step of another sequence (lazy; ground truth and IMU carried along)."""

    def __init__(self, seq: Sequence, start: int = 0, stop: int | None = None, step: int = 1):
        self.base = seq
        self.idx = np.arange(len(seq))[start:stop:step]
        if len(self.idx) == 0:
            raise ValueError(f"{seq.name}: slice [{start}:{stop}:{step}] selects no frames")
        self.name = seq.name
        self.intrinsics = seq.intrinsics
        self.distortion = seq.distortion

    def __len__(self) -> int:
        return len(self.idx)

    @property
    def timestamps(self) -> np.ndarray:
        return self.base.timestamps[self.idx]

    @property
    def gt_poses(self):
        p = self.base.gt_poses
        return None if p is None else p[self.idx]

    @property
    def imu(self):
        return self.base.imu

    @property
    def T_cam_imu(self):
        return self.base.T_cam_imu

    @property
    def gt_mesh(self):
        return self.base.gt_mesh

    @property
    def gt_points(self):
        return self.base.gt_points

    @property
    def gt_trajectory(self):
        return self.base.gt_trajectory

    @property
    def timestamps_ns(self):
        ns = getattr(self.base, "timestamps_ns", None)
        return None if ns is None else np.asarray(ns)[self.idx]

    def load_frame(self, i: int) -> Frame:
        f = self.base.load_frame(int(self.idx[i]))
        t0 = self.timestamps[i - 1] if i > 0 else -np.inf
        f.imu = self.imu_between(t0, f.timestamp)
        return f


def frame_range(seq: Sequence, start: int = 0, count: int | None = None) -> Sequence:
    """Frames start .. start + count - 1 of seq (to its end when count is None), lazily; a
    start past the end is a ValueError naming the length, a count past it a warning."""
    n = len(seq)
    if start < 0 or (count is not None and count < 1):
        raise ValueError(f"{seq.name}: frame range needs start >= 0 and count >= 1, got start "
                         f"{start}, count {count}")
    if start >= n:
        raise ValueError(f"{seq.name}: start frame {start} is past the end of its {n} frames "
                         f"(0 to {n - 1}); pass a smaller --start")
    if count is not None and start + count > n:
        warnings.warn(f"{seq.name}: {count} frames from frame {start} asked, it has {n} frames: "
                      f"running the {n - start} from {start} to the end", stacklevel=2)
    if start == 0 and (count is None or count >= n):
        return seq
    return SliceSequence(seq, start, None if count is None else start + count)
