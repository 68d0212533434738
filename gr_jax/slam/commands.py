"""`gr-jax slam`: monocular SLAM over one sequence -> trajectory, keyframes, map, metrics.

Writes trajectory.txt and keyframes.txt (TUM, T_wc; lost frames left out), map_points.ply,
observations.txt (`timestamp u v depth` of each frame's filtered map points, the format of
`--observations`), trajectory_top.png (top view, estimate Sim3-aligned to ground truth when
there is one) and, last, metrics.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gr_jax.cli_config import add_config_args, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("slam", help="run the monocular SLAM over a sequence",
                       description=__doc__)
    p.add_argument("sequence", help="dataset folder (TUM/EuRoC/ScanNet) or synthetic:SPLIT/NAME")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--frames", type=positive_int, help="synthetic:SPLIT/NAME only: frames")
    add_config_args(p)
    p.set_defaults(func=run)


def _write_ply(path: Path, xyz: np.ndarray) -> None:
    head = f"ply\nformat ascii 1.0\nelement vertex {len(xyz)}\nproperty float x\n" \
           "property float y\nproperty float z\nend_header\n"
    path.write_text(head + "".join(f"{x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in xyz))


def _top_view(path: Path, est: np.ndarray, gt: np.ndarray | None, size: int = 480) -> None:
    """Positions on the two axes of largest spread; estimate red, ground truth green."""
    import cv2
    pts = est if gt is None else np.concatenate([est, gt])
    axes = np.argsort(-pts.std(0))[:2] if len(pts) > 1 else np.array([0, 1])
    lo, hi = pts[:, axes].min(0), pts[:, axes].max(0)
    scale = (size - 40) / max(float((hi - lo).max()), 1e-6)
    img = np.full((size, size, 3), 255, np.uint8)
    for P, colour in ((gt, (0, 160, 0)), (est, (0, 0, 220))):
        if P is not None and len(P) > 1:
            q = ((P[:, axes] - lo) * scale + 20).astype(np.int32)
            q[:, 1] = size - q[:, 1]
            cv2.polylines(img, [q.reshape(-1, 1, 2)], False, colour, 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from gr_jax.cli_config import config_from_args
    from gr_jax.data import open_sequence
    from gr_jax.eval.trajectory import align_trajectory, ate, rpe
    from gr_jax.slam import Slam, TrackingState
    from gr_jax.slam.outputs import tum_rows

    cfg = config_from_args(args)
    kw = {"num_frames": args.frames} if args.frames and args.sequence.startswith("synthetic:") \
        else {}
    seq = open_sequence(args.sequence, **kw)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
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
    (out / "trajectory.txt").write_text("\n".join(tum_rows(t, T, st)) + "\n")
    kfs = slam.keyframes
    ok = np.full(len(kfs), TrackingState.OK)
    (out / "keyframes.txt").write_text("\n".join(tum_rows(
        np.array([k.timestamp for k in kfs]), np.array([k.T_wc for k in kfs]).reshape(-1, 4, 4),
        ok)) + "\n")
    _write_ply(out / "map_points.ply", slam.map_points)
    (out / "observations.txt").write_text("".join(obs_lines))
    tracked = st == TrackingState.OK
    traj = None
    gt = None if seq.gt_poses is None else np.asarray(seq.gt_poses, np.float64)
    est_xyz = T[tracked, :3, 3]
    if gt is not None and tracked.sum() >= 3:
        e = ate(T[tracked], gt[tracked], "sim3")
        r = rpe(T[tracked], gt[tracked], 1, e["scale"])
        s, R, tr = align_trajectory(T[tracked], gt[tracked], "sim3")
        est_xyz = s * est_xyz @ R.T + tr
        traj = {"source": "slam", "ate_rmse": e["rmse"], "rpe_trans": r["trans_rmse"],
                "rpe_rot_deg": r["rot_rmse_deg"], "align": "sim3", "scale": e["scale"]}
    _top_view(out / "trajectory_top.png", est_xyz,
              None if gt is None else gt[np.isfinite(gt[:, 0, 3]), :3, 3])
    metrics = {"sequence": args.sequence, "mode": "mono", "frames": len(seq),
               "trajectory": {**(traj or {"source": "slam"}),
                              "tracked_frames": int(tracked.sum()),
                              "lost_frames": int((st == TrackingState.LOST).sum()),
                              "not_initialized_frames":
                                  int((st == TrackingState.NOT_INITIALIZED).sum())},
               "keyframes": len(kfs), "map_points": len(slam.map_points),
               "runtime": {"wall_s": wall, "fps": len(seq) / wall}}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    print(json.dumps({"out": str(out), **metrics["trajectory"], "fps": round(len(seq) / wall, 2)}))
    return 0
