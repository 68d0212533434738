"""`gr-jax slam`: monocular SLAM over one sequence -> trajectory, keyframes, map, metrics.

Writes trajectory.txt and keyframes.txt (TUM, T_wc; lost frames left out), map_points.ply,
observations.txt (`timestamp u v depth` of each frame's filtered map points, the format of
`--observations`), trajectory.png (top view, estimate Sim3-aligned to ground truth when
there is one) and, last, metrics.json (the trajectory block of `gr-jax run`; lost_frames
counts every untracked frame, not_initialized_frames those before initialisation).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gr_jax.cli_config import add_check, add_config_args, check_sequence_args, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("slam", help="run the monocular SLAM over a sequence",
                       description=__doc__)
    p.add_argument("sequence", help="dataset folder (TUM/EuRoC/ScanNet) or synthetic:SPLIT/NAME")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--frames", type=positive_int, help="synthetic:SPLIT/NAME only: frames")
    add_config_args(p)
    add_check(p, check_sequence_args)
    p.set_defaults(func=run)


def _write_ply(path: Path, xyz: np.ndarray) -> None:
    head = f"ply\nformat ascii 1.0\nelement vertex {len(xyz)}\nproperty float x\n" \
           "property float y\nproperty float z\nend_header\n"
    path.write_text(head + "".join(f"{x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in xyz))


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from gr_jax.cli_config import config_from_args
    from gr_jax.config import to_dict
    from gr_jax.data import open_sequence
    from gr_jax.eval.figures import save_png, trajectory_top_view
    from gr_jax.eval.trajectory import align_trajectory, trajectory_summary
    from gr_jax.outputs import start_output, write_metrics, write_tum_trajectory
    from gr_jax.slam import Slam, TrackingState

    cfg = config_from_args(args)
    kw = {"num_frames": args.frames} if args.frames and args.sequence.startswith("synthetic:") \
        else {}
    seq = open_sequence(args.sequence, **kw)
    out = start_output(args.out)
    slam = Slam(seq.intrinsics, cfg.slam)
    obs_lines = []
    t0 = time.perf_counter()
    for i in tqdm(range(len(seq)), desc="slam", unit="frame"):
        f = seq[i]
        r = slam.track(f.rgb, f.timestamp)
        fp = r.frame_points
        obs_lines += [f"{f.timestamp:.6f} {u:.3f} {v:.3f} {d:.5f}\n"
                      for (u, v), d in zip(fp.uv, fp.depth, strict=True)]
    wall = time.perf_counter() - t0
    t, T, st = slam.trajectory()
    tracked = st == TrackingState.OK
    poses = np.where(tracked[:, None, None], T, np.nan)
    write_tum_trajectory(out / "trajectory.txt", t, poses)
    kfs = slam.keyframes
    write_tum_trajectory(out / "keyframes.txt", np.array([k.timestamp for k in kfs]),
                         np.array([k.T_wc for k in kfs]).reshape(-1, 4, 4))
    _write_ply(out / "map_points.ply", slam.map_points)
    (out / "observations.txt").write_text("".join(obs_lines))
    gt = None if seq.gt_poses is None else np.asarray(seq.gt_poses, np.float64)
    traj = trajectory_summary(poses, gt, np.arange(len(seq)), "slam", "sim3")
    traj["not_initialized_frames"] = int((st == TrackingState.NOT_INITIALIZED).sum())
    est_xyz, gt_xyz = poses[:, :3, 3], None if gt is None else gt[:, :3, 3]
    if traj["ate_rmse"] is not None:
        ok = tracked & np.isfinite(gt).all((1, 2))
        s, R, tr = align_trajectory(poses[ok], gt[ok], "sim3")
        est_xyz = s * est_xyz @ R.T + tr
    save_png(out / "trajectory.png", trajectory_top_view(est_xyz, gt_xyz, lost=~tracked))
    metrics = {"sequence": args.sequence, "mode": "mono", "frames": len(seq),
               "trajectory": traj, "keyframes": len(kfs), "map_points": len(slam.map_points),
               "runtime": {"wall_s": wall, "fps": len(seq) / wall}, "config": to_dict(cfg)}
    write_metrics(out, metrics)
    print(json.dumps({"out": str(out), **traj, "fps": round(len(seq) / wall, 2)}))
    return 0
