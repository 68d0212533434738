"""`gr-jax slam`: monocular SLAM over one sequence -> trajectory, keyframes, map, metrics.

Writes trajectory.txt and keyframes.txt (TUM, T_wc; lost frames left out), map_points.ply,
observations.txt (`timestamp u v depth` of each frame's filtered map points, the format of
`--observations`: by default against the map as it is at the end of the run, see
`slam.refine_points`; frames posed by backfill too), trajectory.png (top view, estimate
Sim3-aligned to ground truth when there is one) and, last, metrics.json (the trajectory
block of `gr-jax run`; lost_frames counts every untracked frame, not_initialized_frames those
before initialisation; map_starts, per map started, the frame and timestamp it started at, its
first keyframe's and the points it started with).

When tracking was lost and a new map started, each map has its own frame and (monocular)
scale: maps.txt lists `timestamp map` for every tracked frame, metrics.json gives the frames of
each map and the ATE of the largest alone (`ate_largest_map`), and a warning says so. The ATE
of trajectory.txt as a whole then aligns unrelated maps as one.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from gr_jax.cli_config import (
    SEQUENCE_HELP,
    add_check,
    add_config_args,
    add_frame_range_args,
    check_sequence_args,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("slam", help="run the monocular SLAM over a sequence",
                       description=__doc__)
    p.add_argument("sequence", help=SEQUENCE_HELP)
    p.add_argument("--out", required=True, help="output folder")
    add_frame_range_args(p)
    add_config_args(p)
    add_check(p, check_sequence_args)
    p.set_defaults(func=run)


def _write_ply(path: Path, xyz: np.ndarray) -> None:
    head = f"ply\nformat ascii 1.0\nelement vertex {len(xyz)}\nproperty float x\n" \
           "property float y\nproperty float z\nend_header\n"
    path.write_text(head + "".join(f"{x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in xyz))


def _map_summary(traj: dict, poses, gt, tracked, maps) -> None:
    """Frames per map and, with several maps and ground truth, the largest map's own ATE."""
    from gr_jax.eval.trajectory import ate
    from gr_jax.slam.system import largest_map

    ids, counts = np.unique(maps[tracked], return_counts=True)
    traj["maps"] = len(ids)
    traj["map_frames"] = counts.tolist()
    if len(ids) > 1 and gt is not None:
        big = largest_map(tracked, maps) & np.isfinite(gt).all((1, 2))
        traj["ate_largest_map"] = ate(poses[big], gt[big])["rmse"] if big.sum() >= 3 else None


def _warn_about(traj: dict, gt, tracked, n: int, init_reason: str = "") -> None:
    if not tracked.any():
        last = f" (the last frame's try: {init_reason}; a longer clip or another --start may " \
            "initialise)" if init_reason else ""
        warnings.warn(f"no frame of {n} was tracked: initialisation needs the camera to "
                      f"translate (not only turn) over textured surfaces{last}", stacklevel=2)
    elif gt is not None and traj["ate_rmse"] is None:
        both = int((tracked & np.isfinite(gt).all((1, 2))).sum())
        warnings.warn(f"ground truth exists but only {both} tracked frames have a pose in it "
                      "(are the ground truth and the images on the same clock?): no ATE",
                      stacklevel=2)
    if traj.get("maps", 1) > 1:
        warnings.warn(f"tracking was lost and the run made {traj['maps']} maps (frames "
                      f"{traj['map_frames']}), each in its own frame and scale; maps.txt tells "
                      "them apart, ate_largest_map is the largest alone", stacklevel=2)


def run(args: argparse.Namespace) -> int:
    from gr_jax.cli_config import config_from_args
    from gr_jax.data import open_sequence
    from gr_jax.data.open import is_tum

    cfg = config_from_args(args)
    kw = {}
    if is_tum(args.sequence):
        kw["use_depth"] = False  # monocular: every rgb.txt image, whatever depth.txt holds
    seq = open_sequence(args.sequence, start=args.start, frames=args.frames, **kw)
    summary = run_slam(seq, cfg, args.out, args.sequence)
    print(json.dumps(summary))
    return 0


def observation_lines(t: float, fp) -> list[str]:
    """observations.txt lines `timestamp u v depth` of one frame's FramePoints."""
    return [f"{t:.6f} {u:.3f} {v:.3f} {d:.5f}\n"
            for (u, v), d in zip(fp.uv, fp.depth, strict=True)]


def merge_observations(lines: list[str], late: list) -> list[str]:
    """The per-frame lines with those of frames posed late (backfill: (timestamp,
    FramePoints)) in time order. A frame with late points keeps only those: it was tracked
    in a map too small to keep, whose scale differs, and posed again in the next."""
    again = {f"{t:.6f}" for t, _ in late}
    kept = [line for line in lines if line.split(" ", 1)[0] not in again]
    new = [line for t, fp in late for line in observation_lines(t, fp)]
    return sorted(kept + new, key=lambda line: float(line.split(" ", 1)[0]))


def run_slam(seq, cfg, out, name: str | None = None, progress: bool = True,
             model=None) -> dict:
    """The SLAM over seq with cfg.slam (images only, or in slam.mode prgbd each frame's depth
    predicted by `model`, default cfg.model's pretrained network; ground truth is read by
    evaluation alone), writing the module docstring's files into the folder out; returns the
    one-line summary (out, the trajectory block, fps). `gr-jax run --slam` calls it too."""
    from tqdm import tqdm

    depth_of = None
    if cfg.slam.mode == "prgbd":
        if model is None:
            from gr_jax.models.depth_model import DepthModel
            model = DepthModel.load(cfg.model)
        depth_of = lambda rgb: np.asarray(model.predict(np.asarray(rgb, np.float32)[None]))[0]
    rec = SlamRecorder(seq, cfg, out)
    for i in tqdm(range(len(seq)), desc="slam", unit="frame", disable=not progress):
        if depth_of is None:
            rec.track(i)
        else:
            f = seq[i]
            rec.track(i, depth_of(f.rgb), f)
    return rec.finish(name)


class SlamRecorder:
    """One SLAM run over seq, frame by frame (`track`), then its files into out (`finish`):
    `run_slam`'s loop, and `gr-jax run`'s online pRGBD loop, which feeds each frame the depth
    of the network being refined."""

    def __init__(self, seq, cfg, out):
        from gr_jax.outputs import start_output
        from gr_jax.slam import Slam

        self.seq, self.cfg = seq, cfg
        self.out = start_output(out)
        self.slam = Slam(seq.intrinsics, cfg.slam)
        self.obs_lines: list[str] = []
        # in track() alone (reading the frame, unless the caller had, and the SLAM; not the
        # depth network)
        self.seconds = 0.0
        self.poses: np.ndarray | None = None  # [N, 4, 4] final T_wc (NaN: lost), by finish()

    def track(self, i: int, depth: np.ndarray | None = None, frame=None):
        """Track frame i of seq (depth [H, W] metres in pRGBD; frame: seq[i] if the caller has
        read it already); returns its TrackResult."""
        t0 = time.perf_counter()
        f = self.seq[i] if frame is None else frame
        r = self.slam.track(f.rgb, f.timestamp, depth)
        self.seconds += time.perf_counter() - t0
        self.obs_lines += observation_lines(f.timestamp, r.frame_points)
        return r

    def finish(self, name: str | None = None) -> dict:
        """Write the files for the frames tracked so far; returns the one-line summary."""
        from gr_jax.config import to_dict
        from gr_jax.eval.figures import save_png, trajectory_top_view
        from gr_jax.eval.trajectory import align_trajectory, trajectory_summary
        from gr_jax.geometry.poses_np import orthonormalize
        from gr_jax.outputs import write_metrics, write_tum_trajectory
        from gr_jax.slam import TrackingState

        seq, cfg, out, slam = self.seq, self.cfg, self.out, self.slam
        t0 = time.perf_counter()
        slam.finish()  # work waiting for later frames (a deferred backfill)
        wall = self.seconds + time.perf_counter() - t0
        if cfg.slam.refine_points == "final":
            obs_lines = [line for t, fp in slam.final_frame_points()
                         for line in observation_lines(t, fp)]
        else:
            obs_lines = merge_observations(self.obs_lines, slam.late_frame_points())
        t, T, st = slam.trajectory()
        n = len(t)
        tracked = st == TrackingState.OK
        poses = np.where(tracked[:, None, None], T, np.nan)
        self.poses = poses
        write_tum_trajectory(out / "trajectory.txt", t, poses)
        kfs = slam.keyframes
        write_tum_trajectory(out / "keyframes.txt", np.array([k.timestamp for k in kfs]),
                             orthonormalize(np.array([k.T_wc for k in kfs]).reshape(-1, 4, 4)))
        _write_ply(out / "map_points.ply", slam.map_points)
        (out / "observations.txt").write_text("".join(obs_lines))
        gt = None if seq.gt_poses is None else np.asarray(seq.gt_poses, np.float64)[:n]
        traj = trajectory_summary(poses, gt, np.arange(n), "slam", "sim3")
        traj["not_initialized_frames"] = int((st == TrackingState.NOT_INITIALIZED).sum())
        maps = slam.map_ids()
        (out / "maps.txt").write_text("".join(f"{ts:.6f} {m}\n" for ts, m, ok in
                                              zip(t, maps, tracked, strict=True) if ok))
        _map_summary(traj, poses, gt, tracked, maps)
        _warn_about(traj, gt, tracked, n, slam.initializer.last_reason)
        est_xyz, gt_xyz = poses[:, :3, 3], None if gt is None else gt[:, :3, 3]
        if traj["ate_rmse"] is not None:
            ok = tracked & np.isfinite(gt).all((1, 2))
            s, R, tr = align_trajectory(poses[ok], gt[ok], "sim3")
            est_xyz = s * est_xyz @ R.T + tr
        save_png(out / "trajectory.png", trajectory_top_view(est_xyz, gt_xyz, lost=~tracked))
        metrics = {"sequence": name or seq.name, "mode": cfg.slam.mode, "frames": n,
                   "trajectory": traj, "keyframes": len(kfs),
                   "map_points": len(slam.map_points), "alignments": slam.alignments,
                   "map_starts": [dict(st, timestamp=float(t[st["frame"]]),
                                       reference_timestamp=float(t[st["reference"]]))
                                  for st in slam.map_starts],
                   "final_alignment": slam.final_summary,
                   "runtime": {"wall_s": wall, "fps": n / wall}, "config": to_dict(cfg)}
        write_metrics(out, metrics)
        summary = {"out": str(out), **traj, "fps": round(n / wall, 2)}
        if not tracked.any():
            summary["init_reason"] = slam.initializer.last_reason
        return summary
