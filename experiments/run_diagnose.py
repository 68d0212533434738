"""Diagnose a `gr-jax run` output folder on a synthetic sequence against its ground truth:
which saved depth frames are off (median ratio to ground-truth depth), what fusing from frame k
on does to the mesh, and how the run's trajectory scale drifts (Sim3 over sliding windows).

    python experiments/run_diagnose.py RUN_DIR val/mav --frames 90 [--from 0 1 2 5] [--window 30]

Reads RUN_DIR/depth/*.png (TUM, metres x 5000) and RUN_DIR/trajectory.txt; ground truth is used
here for diagnosis only. Fusion uses the ground-truth poses in oracle runs and the run's own
poses, moved onto the ground truth by the trajectory's Sim3, otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from gr_jax.config import Config
from gr_jax.data.files import read_depth
from gr_jax.data.synthetic import load_sequence
from gr_jax.data.tum import read_trajectory
from gr_jax.eval.trajectory import align_trajectory
from gr_jax.pipeline import fuse


def load_run(run: Path, seq):
    """(idx [N] frame of each trajectory pose, T [N] the run's poses, gt [N] ground-truth
    poses, s the trajectory's Sim3 scale onto the ground truth, Tw [N] the run's poses moved
    onto the ground truth by that Sim3, depths [N] the run's saved depth times s)."""
    stamps, T = read_trajectory(run / "trajectory.txt")
    ts = np.asarray(seq.timestamps)
    idx = np.array([int(np.argmin(abs(ts - t))) for t in stamps])
    gt = np.asarray(seq.gt_poses)[idx]
    s, R, t = align_trajectory(T, gt, "sim3")
    A = np.eye(4)
    A[:3, :3], A[:3, 3] = s * R, t
    Tw = A @ T
    Tw[:, :3, :3] /= s  # rotations stay rotations; positions are in the ground truth's frame
    # depth/<timestamp>.png as gr_jax.outputs.write_depth_pngs names them, in the run's scale
    depths = [read_depth(run / "depth" / f"{float(x):.6f}.png", "run", 5000.0) * s
              for x in stamps]
    return idx, T, gt, s, Tw, depths


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run")
    p.add_argument("sequence", help="SPLIT/NAME of the synthetic sequence the run used")
    p.add_argument("--frames", type=int, required=True, help="the run's --frames")
    p.add_argument("--from", dest="starts", type=int, nargs="*", default=[0, 1, 2, 5])
    p.add_argument("--window", type=int, default=30)
    args = p.parse_args()
    split, name = args.sequence.split("/")
    seq = load_sequence(split, name, num_frames=args.frames, progress=False)
    idx, T, gt, s, Tw, depths = load_run(Path(args.run), seq)
    print(f"trajectory: {len(idx)} poses, Sim3 scale onto ground truth {s:.3f}")
    print("depth / ground truth, median per frame (first 8, then every 10th):")
    for k in [*range(min(8, len(idx))), *range(10, len(idx), 10)]:
        g = seq[int(idx[k])].depth
        v = (g > 0.1) & (depths[k] > 0)
        print(f"  frame {idx[k]}: {np.median(depths[k][v] / g[v]):.3f}")
    gp = seq.gt_mesh.sample(300000, seed=0)
    tree = cKDTree(gp)
    for a in args.starts:
        ks = list(range(a, len(idx)))
        fusion = fuse(seq, {"index": idx}, Tw.astype(np.float32), Config(), ks,
                      [depths[k] for k in ks], progress=False)
        mesh = fusion.extract_mesh()
        d, _ = tree.query(mesh.sample(100000, seed=0))
        print(f"fused from frame {idx[a]}: mesh accuracy (mean distance to ground truth) "
              f"{d.mean():.3f} m, median {np.median(d):.3f}, over 0.3 m {(d > 0.3).mean():.3f}")
    W = args.window
    scales = [align_trajectory(T[i:i + W], gt[i:i + W], "sim3")[0]
              for i in range(0, len(T) - W + 1, W // 2)]
    print(f"Sim3 scale over {W}-frame windows (every {W // 2}): "
          + " ".join(f"{x:.2f}" for x in scales))


if __name__ == "__main__":
    main()
