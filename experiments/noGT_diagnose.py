"""What holds a ground-truth-free run back, on a synthetic sequence (ground truth read here only).

    python experiments/noGT_diagnose.py points OBS.txt val/mav --frames 150
    python experiments/noGT_diagnose.py fuse RUN_DIR val/mav --frames 150
    python experiments/noGT_diagnose.py observations - val/handheld --frames 150

`points`: the accuracy of a SLAM observations file (`gr-jax slam`'s observations.txt): each
point's depth over the ground-truth depth at its pixel, relative to the frame's median ratio
(so the map's scale and its drift drop out), at the nearest pixel and at the best of the 3x3
around it (a corner on a depth edge reads the wrong side at the nearest pixel); and the
frame medians' spread (the map's scale drift, relative to the run's median).

`fuse`: a `gr-jax run` folder's saved depth fused four ways and scored like the run's mesh
(F@tau, accuracy, completeness): with the run's own poses (moved onto the ground truth by the
trajectory's Sim3, as the run is scored), with the ground-truth poses, and both again with each
frame's depth rescaled to its ground-truth median. The gaps split the mesh's error into the
poses, the depth's per-frame scale (against the poses) and the depth's shape.

`observations` (path unused, give -): runs the SLAM at the defaults with slam.final_alignment
off, then triangulates each map point (>= 3 keyframes) with the ground-truth poses from its
own keyframe observations, before and after the default end of a run (alignment, final BA):
the depth error that the observed pixels alone leave (relative to the true depth at the first
observation), with the poses taken out. Then the point depth-error bound's split of those points
(`point_depth_error` <= 0.03, after the final BA).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from run_diagnose import load_run  # experiments/, the script's own folder

from gr_jax.config import Config
from gr_jax.data.synthetic import load_sequence
from gr_jax.eval.map_points import triangulated_depth_errors
from gr_jax.pipeline import _mesh_block, fuse
from gr_jax.refine.inputs import read_observations


def points(seq, path: Path) -> None:
    t, uv, d = read_observations(path)
    ts = np.asarray(seq.timestamps)
    fi = np.abs(ts[None, :] - t[:, None]).argmin(1)
    near, best, medians = [], [], []
    for i in np.unique(fi):
        g = np.asarray(seq[int(i)].depth)
        m = fi == i
        u = np.clip(np.rint(uv[m]).astype(int), 1, [g.shape[1] - 2, g.shape[0] - 2])
        r = d[m] / g[u[:, 1], u[:, 0]]
        med = np.median(r)
        medians.append(med)
        around = np.stack([d[m] / g[u[:, 1] + dy, u[:, 0] + dx]
                           for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
        near.append(np.abs(r / med - 1))
        best.append(np.min(np.abs(around / med - 1), 0))
    near, best = np.concatenate(near), np.concatenate(best)
    medians = np.array(medians) / np.median(medians)
    print(f"{path}: {len(t)} points in {len(medians)} of {len(seq)} frames")
    for name, e in (("nearest pixel", near), ("best of 3x3", best)):
        print(f"  relative depth error, {name}: median {np.median(e):.3f}, p90 "
              f"{np.percentile(e, 90):.3f}, over 10 % {np.mean(e > 0.1):.3f}")
    print(f"  frame median ratio / run median: p5 {np.percentile(medians, 5):.3f}, p95 "
          f"{np.percentile(medians, 95):.3f}")


def fused(seq, run: Path) -> None:
    idx, _, gt, _, own, depths = load_run(run, seq)
    rescaled = []
    for k, dk in enumerate(depths):
        g = np.asarray(seq[int(idx[k])].depth)
        v = (g > 0.1) & (dk > 0)
        rescaled.append(dk * np.median(g[v] / dk[v]))
    cfg, result = Config(), {"index": idx}
    ks = list(range(len(idx)))
    for name, poses, ds in (("own poses", own, depths), ("ground-truth poses", gt, depths),
                            ("own poses, per-frame ground-truth median scale", own, rescaled),
                            ("ground-truth poses, per-frame ground-truth median scale", gt,
                             rescaled)):
        mesh = fuse(seq, result, poses.astype(np.float32), cfg, ks, ds, progress=False
                    ).extract_mesh()
        m = _mesh_block(seq, mesh, result, (1.0, np.eye(3), np.zeros(3)), cfg)
        print(f"{name}: F@{m['tau']:.2f} {m['fscore']:.3f}, accuracy {m['accuracy']:.3f} m, "
              f"completeness {m['completeness']:.3f} m")


BOUND = 0.03  # the predicted depth error split (slam.refine_max_depth_error is off by default)


def observations(seq, _path) -> None:
    from gr_jax.slam import Slam, SlamConfig
    from gr_jax.slam.final_alignment import point_depth_error
    from gr_jax.slam.frontend import to_gray

    cfg = SlamConfig(final_alignment=False)
    slam = Slam(seq.intrinsics, cfg)
    gray = {}
    for i in range(len(seq)):
        gray[i] = to_gray(seq[i].rgb)
        slam.track(gray[i], seq.timestamps[i])
    slam.finish()
    images = {kf.frame_index: gray[kf.frame_index] for kf in slam.map.keyframes.values()}

    def report(tag, e):
        e = e[np.isfinite(e)]
        if not e.size:
            print(f"  {tag}: no points")
            return
        print(f"  {tag}: {len(e)} points, depth error median {np.median(e):.3f}, p90 "
              f"{np.percentile(e, 90):.3f}, over 10 % {np.mean(e > 0.1):.3f}")

    print(f"{seq.name}: map points triangulated with ground-truth poses from their own "
          "keyframe observations")
    report("as tracked", triangulated_depth_errors(slam.map, seq)[1])
    d = SlamConfig()
    slam.cfg, slam._images = d, images  # the default end of a run: alignment, then final BA
    slam._final_refinement()
    if not slam.final_summary:
        print("  the map has fewer than 3 keyframes: nothing aligned")
        return
    ids, e = triangulated_depth_errors(slam.map, seq)
    c = slam.final_summary[-1]
    report(f"aligned ({c['aligned']} of {c['observations']} observations moved, "
           f"{c['dropped']} dropped)", e)
    pe = point_depth_error(slam.map, ids, slam.K, d.refine_min_residual_px)
    within = pe <= BOUND
    report(f"  of them predicted within {BOUND} after the final BA", e[within])
    report("  predicted above", e[~within])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("what", choices=("points", "fuse", "observations"))
    p.add_argument("path", type=Path, help="observations file (points), run folder (fuse), "
                   "- (observations)")
    p.add_argument("sequence", help="SPLIT/NAME of the synthetic sequence")
    p.add_argument("--frames", type=int, required=True, help="the run's --frames")
    args = p.parse_args()
    split, name = args.sequence.split("/")
    seq = load_sequence(split, name, num_frames=args.frames, progress=False)
    {"points": points, "fuse": fused, "observations": observations}[args.what](seq, args.path)


if __name__ == "__main__":
    main()
