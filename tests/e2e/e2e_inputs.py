"""Inputs of the end-to-end tests derived from one tiny synthetic clip (see conftest.py)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
from ci_model import CI_MODEL_ARGS

from gr_jax.cli import main

SPLIT, NAME = "val", "mav"  # never tune or test on `test` sequences
W, H, N = 128, 96, 16
# Frames whose pose the injected trajectory file leaves out: an interior gap and the last frame.
DROPPED = (6, 7, 15)
SCALE = 3.7  # an arbitrary monocular scale (not a power of two, so float rounding shows)
POINT_FRACTION = 0.015  # of the pixels, as the oracle's map points
TRAJ_NOISE = 0.004  # metres, per-frame random-walk translation noise of the "estimate"


def copy_tum(tum_dir: Path, dest: Path) -> Path:
    """A writable copy of the TUM export, for tests that damage it."""
    shutil.copytree(tum_dir, dest)
    return dest


def write_tum_poses(path: Path, stamps: np.ndarray, T_wc: np.ndarray) -> Path:
    from gr_jax.geometry.poses_np import quat_from_pose

    trans, quat = quat_from_pose(np.asarray(T_wc, np.float64), "xyzw")
    lines = [f"{t:.6f} " + " ".join(f"{v:.9f}" for v in (*p, *q)) + "\n"
             for t, p, q in zip(stamps, trans, quat, strict=True)]
    path.write_text("# timestamp tx ty tz qx qy qz qw\n" + "".join(lines))
    return path


@dataclasses.dataclass(frozen=True)
class Estimate:
    """An injected 'estimated' trajectory in some scale, with its map-point files.

    posed: frame indices that have a pose line; T_wc [len(posed), 4, 4] as written;
    trajectory / observations / points: the files; scale: the factor applied to ground truth.
    """

    scale: float
    posed: np.ndarray
    T_wc: np.ndarray
    trajectory: Path
    observations: Path
    points: Path


def make_estimate(clip, folder: Path, scale: float, noise: float = TRAJ_NOISE) -> Estimate:
    """Ground-truth poses with a seeded random-walk translation error (`noise` metres per
    frame), the frames in DROPPED left out, everything (translations, depths, points)
    multiplied by `scale`."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(7)
    gt = np.asarray(clip.gt_poses, np.float64)
    noisy = gt.copy()
    noisy[:, :3, 3] += np.cumsum(rng.normal(0.0, noise, (len(gt), 3)), axis=0)
    posed = np.array([i for i in range(len(clip)) if i not in DROPPED])
    T = noisy[posed].copy()
    T[:, :3, 3] *= scale
    stamps = np.asarray(clip.timestamps, np.float64)
    traj = write_tum_poses(folder / "trajectory.txt", stamps[posed], T)

    # Observations: ground-truth depth at seeded pixels of every posed frame ('timestamp u v d').
    K = np.asarray(clip.intrinsics.K, np.float64)
    obs_lines, world = [], []
    pick_rng = np.random.default_rng(11)
    for i in posed:
        f = clip[int(i)]
        v, u = np.nonzero(np.isfinite(f.depth) & (f.depth > 0))
        k = pick_rng.choice(len(u), int(POINT_FRACTION * f.depth.size), replace=False)
        u, v, d = u[k].astype(np.float64), v[k].astype(np.float64), f.depth[v[k], u[k]]
        obs_lines += [f"{stamps[i]:.6f} {a:.3f} {b:.3f} {c * scale:.6f}\n"
                      for a, b, c in zip(u, v, d, strict=True)]
        xc = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)
        world.append(xc @ gt[i, :3, :3].T + gt[i, :3, 3])
    obs = folder / "observations.txt"
    obs.write_text("# timestamp u v depth\n" + "".join(obs_lines))
    pts = folder / "points.npy"
    np.save(pts, np.concatenate(world) * scale)
    return Estimate(scale, posed, T, traj, obs, pts)


@dataclasses.dataclass
class Run:
    argv: list[str]
    code: int
    out: Path
    stdout: str
    stderr: str


class CliRunner:
    """`gr_jax.cli.main(argv)` in-process, each distinct command line run once per session."""

    def __init__(self, root: Path):
        self.root = root
        self.cache: dict[tuple[str, ...], Run] = {}

    def __call__(self, capfd_or_sys, command: str, *args: str | Path) -> Run:
        argv = [command, *map(str, args)]
        key = tuple(argv)
        if key not in self.cache:
            out = self.root / f"out_{len(self.cache):02d}"
            # the CI model first: a --set of the test itself (model=nope) still wins
            code = main([argv[0], *CI_MODEL_ARGS, *argv[1:], "--out", str(out)])
            captured = capfd_or_sys.readouterr()
            self.cache[key] = Run(argv, code, out, captured.out, captured.err)
        return self.cache[key]
