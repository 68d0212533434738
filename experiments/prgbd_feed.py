"""The pRGBD SLAM (slam.mode prgbd) fed a chosen depth per frame, against ground truth.

    python experiments/prgbd_feed.py val/mav --frames 150 --depth gt|gtscale0.1|mono|RUN_DIR
        [--set slam.KEY=VALUE ...]

--depth: `gt` the true depth; `gtscaleX` the true depth times a random per-frame factor in
[1 - X, 1 + X]; `mono` no depth (the monocular SLAM); a `gr-jax run` folder: its saved refined
depth (RUN_DIR/depth/<timestamp>.png). Prints one JSON line: ATE (Sim3), tracked frames, the
Sim3 scale onto the ground truth and the scale of 30-frame windows over it (drift).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gr_jax.config import load_config
from gr_jax.data.files import read_depth
from gr_jax.data.synthetic import load_sequence
from gr_jax.eval.trajectory import align_trajectory, trajectory_summary
from gr_jax.slam import Slam, TrackingState


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("sequence", help="SPLIT/NAME")
    p.add_argument("--frames", type=int, required=True)
    p.add_argument("--depth", required=True)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    args = p.parse_args()
    split, name = args.sequence.split("/")
    seq = load_sequence(split, name, num_frames=args.frames, progress=False)
    mode = "mono" if args.depth == "mono" else "prgbd"
    cfg = load_config(overrides=[f"slam.mode={mode}", *args.overrides]).slam
    slam = Slam(seq.intrinsics, cfg)
    rng = np.random.default_rng(0)
    for i in range(len(seq)):
        f = seq[i]
        if args.depth == "mono":
            d = None
        elif args.depth == "gt":
            d = f.depth
        elif args.depth.startswith("gtscale"):
            d = f.depth * (1 + float(args.depth[7:]) * rng.uniform(-1, 1))
        else:
            d = read_depth(Path(args.depth) / "depth" / f"{f.timestamp:.6f}.png", "run", 5000.0)
            d = np.where(d > 0, d, np.nan)
        slam.track(f.rgb, f.timestamp, d)
    slam.finish()
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    gt = np.asarray(seq.gt_poses, np.float64)
    poses = np.where(ok[:, None, None], T, np.nan)
    summary = trajectory_summary(poses, gt, np.arange(len(seq)), "slam", "sim3")
    s = align_trajectory(T[ok], gt[ok], "sim3")[0]
    W = 30
    windows = [align_trajectory(T[i:i + W], gt[i:i + W], "sim3")[0] / s
               for i in range(0, len(T) - W + 1, W // 2) if ok[i:i + W].all()]
    print(json.dumps({"sequence": args.sequence, "depth": args.depth, "set": args.overrides,
                      "ate_rmse": round(summary["ate_rmse"], 4), "tracked": int(ok.sum()),
                      "map_scale_over_gt": round(1 / s, 3),
                      "window_scales": [round(x, 2) for x in windows]}))


if __name__ == "__main__":
    main()
