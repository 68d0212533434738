"""Synthetic sequences: plan (scene, trajectory, IMU), render once into the cache, read back.

Cache layout: `cache_dir()/synthetic/<split>/<name>_<W>x<H>_<N>/` with `rgb.npy` (uint8
[N, H, W, 3], sensor output), `depth.npy` (float32 [N, H, W] metric z-depth), `meta.npz`
(timestamps, poses T_wc, imu, imu_bias, T_cam_imu, K) and `meta.json` (spec, version). A
folder is written under a temporary name and renamed when complete, so a half-written
sequence is never read.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from gr_jax.data.sequence import Frame, StampedSequence, cache_dir
from gr_jax.data.synthetic import motions
from gr_jax.data.synthetic.imu import synthesize_imu
from gr_jax.data.synthetic.mesh import scene_mesh
from gr_jax.data.synthetic.primitives import Scene
from gr_jax.data.synthetic.renderer import render
from gr_jax.data.synthetic.scenes import make_scene
from gr_jax.data.synthetic.sensor import SensorModel, apply_sensor, exposure_times
from gr_jax.data.synthetic.splits import FPS, SequenceSpec, get_spec
from gr_jax.data.synthetic.trajectories import Trajectory
from gr_jax.geometry.camera import Intrinsics

CACHE_VERSION = 5  # bump whenever scenes, motions or the renderer change their output
FRAME_T0 = 0.5  # first frame on the trajectory clock; the IMU starts at 0
RENDER_THREADS = 2


def synthetic_intrinsics(width: int, height: int) -> Intrinsics:
    """The synthetic pinhole camera: ~64 degree horizontal field of view, principal point
    slightly off-centre (so code that assumes a centred one is caught)."""
    f = 0.8 * width
    return Intrinsics.create(f, f, (width - 1) / 2 + 0.01 * width,
                             (height - 1) / 2 - 0.01 * height, width, height)


def _holds(motion: str, duration: float) -> tuple[tuple, tuple]:
    if motion == "rotation":
        holds = ((0.15 * duration, 0.45 * duration), (0.6 * duration, 0.9 * duration))
        return holds, ()
    if motion == "static":
        holds = ((0.0, 0.2 * duration), (0.5 * duration, 0.7 * duration))
        return holds, holds
    return (), ()


def make_trajectory(spec: SequenceSpec, scene: Scene, duration: float) -> Trajectory:
    """The spec's camera motion over [0, duration] s, deterministic in spec.motion_seed."""
    rng = np.random.default_rng(spec.motion_seed)
    if spec.motion == "mav":
        return motions.mav_trajectory(rng, scene, duration, spec.mav_start - FRAME_T0)
    if spec.motion == "fast":
        return motions.fast_trajectory(rng, scene, duration)
    if spec.motion in ("handheld", "rotation", "static"):
        pos_holds, rot_holds = _holds(spec.motion, duration)
        return motions.handheld_trajectory(rng, scene, duration, pos_holds=pos_holds,
                                           rot_holds=rot_holds)
    raise ValueError(f"motion: unknown motion {spec.motion!r}")


def spec_scene(spec: SequenceSpec) -> Scene:
    """The spec's room."""
    return make_scene(spec.room_seed, texture_group=spec.texture_group, style=spec.style)


@dataclasses.dataclass
class Plan:
    """Everything of a sequence except its pixels."""

    spec: SequenceSpec
    scene: Scene
    trajectory: Trajectory
    intrinsics: Intrinsics
    timestamps: np.ndarray
    poses: np.ndarray
    imu: np.ndarray
    imu_bias: np.ndarray
    sensor: SensorModel


def plan_sequence(spec: SequenceSpec, width: int, height: int, num_frames: int) -> Plan:
    """Scene, trajectory (long enough for max(num_frames, spec frames)), poses and IMU."""
    n_traj = max(num_frames, spec.num_frames)
    duration = FRAME_T0 + n_traj / FPS + 0.5
    scene = spec_scene(spec)
    traj = make_trajectory(spec, scene, duration)
    t = FRAME_T0 + np.arange(n_traj) / FPS
    rng = np.random.default_rng(spec.motion_seed + 1)
    # The IMU is drawn over the canonical length at least and cut after: the sensor model,
    # drawn next, and the IMU samples are then those of the canonical clip for any shorter one
    imu, bias = synthesize_imu(traj, motions.T_CAM_IMU, 0.0, float(t[-1]) + 0.1, rng)
    sensor = SensorModel.random(rng, spec.exposure, spec.blur_samples)
    t = t[:num_frames]
    keep = imu[:, 0] <= float(t[-1]) + 0.1 + 1e-9
    imu, bias = imu[keep], bias[keep]
    return Plan(spec, scene, traj, synthetic_intrinsics(width, height), t, traj.poses(t), imu,
                bias, sensor)


def _frame(plan: Plan, key: jax.Array, i: int, times: np.ndarray):
    """Frame i: (rgb uint8 [H, W, 3] after blur and sensor, depth float32 [H, W])."""
    poses = plan.trajectory.poses(times).astype(np.float32)
    outs = [render(plan.scene, plan.intrinsics, T, normals=False) for T in poses]
    irr = sum(o["rgb"] for o in outs) / len(outs)
    sen = plan.sensor
    img = apply_sensor(irr, jax.random.fold_in(key, i), sen.vignetting, sen.gain,
                       sen.read_noise, sen.shot_noise)
    return np.asarray(img), np.asarray(outs[len(outs) // 2]["depth"])


def render_frames(plan: Plan, progress: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """All frames: (rgb uint8 [N, H, W, 3] after blur and sensor, depth float32 [N, H, W]).

    Two frames are in flight at a time (threads; XLA releases the GIL), one per core."""
    n = len(plan.timestamps)
    H, W = plan.intrinsics.height, plan.intrinsics.width
    rgb = np.zeros((n, H, W, 3), np.uint8)
    depth = np.zeros((n, H, W), np.float32)
    sub_t = exposure_times(plan.timestamps, plan.sensor)
    key = jax.random.PRNGKey(plan.spec.motion_seed)
    with tqdm(total=n, desc=f"render {plan.spec.split}/{plan.spec.name}", unit="frame",
              disable=not progress) as bar, ThreadPoolExecutor(RENDER_THREADS) as pool:
        for i, (img, d) in enumerate(pool.map(lambda i: _frame(plan, key, i, sub_t[i]),
                                              range(n))):
            rgb[i], depth[i] = img, d
            bar.update(1)
    return rgb, depth


class SyntheticSequence(StampedSequence):
    """A rendered synthetic sequence (arrays in memory or memory-mapped from the cache)."""

    def __init__(self, spec: SequenceSpec, intrinsics: Intrinsics, rgb, depth, meta: dict):
        self.spec = spec
        self.name = f"synthetic/{spec.split}/{spec.name}"
        self.intrinsics = intrinsics
        self.images = rgb
        self.depths = depth
        self._t = np.asarray(meta["timestamps"], np.float64)
        self._poses = np.asarray(meta["poses"], np.float64)
        self._imu = np.asarray(meta["imu"], np.float64)
        self.imu_bias = np.asarray(meta["imu_bias"], np.float64)
        self._T_cam_imu = np.asarray(meta["T_cam_imu"], np.float64)
        self._scene = None
        self._mesh = None


    @property
    def imu(self) -> np.ndarray:
        return self._imu

    @property
    def T_cam_imu(self) -> np.ndarray:
        return self._T_cam_imu

    @property
    def scene(self) -> Scene:
        if self._scene is None:
            self._scene = spec_scene(self.spec)
        return self._scene

    @property
    def gt_mesh(self):
        if self._mesh is None:
            self._mesh = scene_mesh(self.scene)
        return self._mesh

    def load_frame(self, i: int) -> Frame:
        t0 = self._t[i - 1] if i > 0 else -np.inf
        return Frame(timestamp=float(self._t[i]),
                     rgb=np.asarray(self.images[i], np.float32) / 255.0,
                     depth=np.array(self.depths[i], np.float32), T_wc=self._poses[i],
                     imu=self.imu_between(t0, self._t[i]))


def _meta(plan: Plan) -> dict:
    return dict(timestamps=plan.timestamps, poses=plan.poses, imu=plan.imu,
                imu_bias=plan.imu_bias, T_cam_imu=motions.T_CAM_IMU,
                K=np.asarray(plan.intrinsics.K, np.float64))


def _write(folder: Path, plan: Plan, rgb: np.ndarray, depth: np.ndarray) -> None:
    tmp = folder.with_name(f"{folder.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    np.save(tmp / "rgb.npy", rgb)
    np.save(tmp / "depth.npy", depth)
    np.savez(tmp / "meta.npz", **_meta(plan))
    info = dict(version=CACHE_VERSION, spec=dataclasses.asdict(plan.spec),
                width=plan.intrinsics.width, height=plan.intrinsics.height, frames=len(rgb),
                canonical_prefix=True)
    (tmp / "meta.json").write_text(json.dumps(info, indent=1))
    if folder.exists():  # stale (another version or spec): move it out of the way first
        stale = folder.with_name(f"{folder.name}.stale-{os.getpid()}")
        os.replace(folder, stale)
        shutil.rmtree(stale, ignore_errors=True)
    try:
        os.replace(tmp, folder)
    except OSError:  # another process finished the same sequence first
        shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / "meta.json").exists():
            raise


def _read(folder: Path, spec: SequenceSpec) -> SyntheticSequence | None:
    try:
        info = json.loads((folder / "meta.json").read_text())
        if info.get("version") != CACHE_VERSION or info.get("spec") != dataclasses.asdict(spec):
            return None
        if info.get("frames", 0) < spec.num_frames and not info.get("canonical_prefix"):
            return None  # a short clip rendered before its sensor was the canonical one's
        meta = dict(np.load(folder / "meta.npz"))
        rgb = np.load(folder / "rgb.npy", mmap_mode="r")
        depth = np.load(folder / "depth.npy", mmap_mode="r")
    except (OSError, ValueError, KeyError):
        return None
    intr = Intrinsics.from_matrix(meta["K"], info["width"], info["height"])
    return SyntheticSequence(spec, intr, rgb, depth, meta)


def sequence_folder(split: str, name: str, width: int, height: int, num_frames: int) -> Path:
    """Cache folder of one rendered sequence."""
    return cache_dir() / "synthetic" / split / f"{name}_{width}x{height}_{num_frames}"


def load_sequence(split: str, name: str, *, width: int = 320, height: int = 240,
                  num_frames: int | None = None, cache: bool = True,
                  progress: bool = True) -> SyntheticSequence:
    """A named synthetic sequence, rendered on first use and read from the cache afterwards.

    `num_frames` below the spec's length gives a prefix of the canonical sequence.
    """
    spec = get_spec(split, name)
    n = spec.num_frames if num_frames is None else int(num_frames)
    return load_spec(spec, sequence_folder(split, name, width, height, n), width=width,
                     height=height, num_frames=n, cache=cache, progress=progress)


def load_spec(spec: SequenceSpec, folder: Path, *, width: int = 320, height: int = 240,
              num_frames: int | None = None, cache: bool = True,
              progress: bool = True) -> SyntheticSequence:
    """The sequence of any spec (a variant of a named one, say), rendered on first use and
    cached in `folder` (its meta names the spec: a different spec renders again)."""
    n = spec.num_frames if num_frames is None else int(num_frames)
    if n < 1 or width < 8 or height < 8:
        raise ValueError(f"num_frames/width/height: need >= 1 / >= 8 / >= 8, got "
                         f"{n}/{width}/{height}")
    if cache and (seq := _read(folder, spec)) is not None:
        return seq
    plan = plan_sequence(spec, width, height, n)
    rgb, depth = render_frames(plan, progress)
    if cache:
        _write(folder, plan, rgb, depth)
        if (seq := _read(folder, spec)) is not None:
            return seq
    return SyntheticSequence(spec, plan.intrinsics, rgb, depth, _meta(plan))
