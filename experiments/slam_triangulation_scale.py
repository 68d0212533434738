"""How far off are the points a keyframe pair triangulates, by the pair's baseline? (train/val)

    python experiments/slam_triangulation_scale.py train/room_016:450 [--frames 380]
        [--from 340] [--set slam.KEY=VALUE ...]

Runs the SLAM on a synthetic sequence and, for every keyframe pair that local mapping
triangulates new points from (descriptor matches along epipolar lines,
`local_mapping.triangulate_pair`), prints the pair's baseline over the partner's median scene
depth (before the pair's points) and the median of the new points' map depth over their true
depth in the new keyframe (at the pixel holding each point, `bridge.depth_at`).
A map whose points are right has one such ratio everywhere (its scale); a pair whose ratio
falls below the map's makes points too near. Then a table by baseline ratio. Diagnosis only:
ground truth is read here, never by the SLAM.
"""

from __future__ import annotations

import argparse

import numpy as np
from _slam_cli import sequence_parser, settings_and_sequence  # experiments/ beside this script

import gr_jax.slam.local_mapping as lm
from gr_jax.slam import Slam
from gr_jax.slam.bridge import depth_at
from gr_jax.slam.frontend import to_gray

BINS = (0.0, 0.02, 0.03, 0.05, 0.08, 0.12, np.inf)


def main() -> None:
    p = sequence_parser(__doc__, frames_help=None,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--from", dest="start", type=int, default=0,
                   help="print and count pairs whose new keyframe is at this frame or later")
    args = p.parse_args()
    root, seq = settings_and_sequence(p, args)
    cfg = root.slam
    pairs = []
    plain = lm.triangulate_pair

    def measured(mp, kf1, kf2, K, c):
        depth = lm.median_depth(mp, kf2)  # before the pair's points: the partner test's value
        ratio = np.linalg.norm(kf1.T_wc[:3, 3] - kf2.T_wc[:3, 3]) / depth if depth > 0 else np.inf
        before = mp.size
        n = plain(mp, kf1, kf2, K, c)
        if kf1.frame_index < args.start or n == 0:
            return n
        f = np.flatnonzero(kf1.point_ids >= before)
        z = (mp.xyz[kf1.point_ids[f]] - kf1.T_wc[:3, 3]) @ kf1.T_wc[:3, 2]
        true = depth_at(kf1.features.uv[f], seq[kf1.frame_index].depth,
                        (seq.intrinsics.width, seq.intrinsics.height))
        ok = (z > 0) & np.isfinite(true) & (true > 0)
        r = z[ok] / true[ok]
        scale = float(np.median(r)) if r.size else float("nan")
        pairs.append((kf1.frame_index, kf2.frame_index, ratio, r))
        print(f"keyframes at frames {kf1.frame_index}-{kf2.frame_index}: baseline / depth "
              f"{ratio:.4f}, {r.size} new points, map / true depth {scale:.3f}", flush=True)
        return n

    lm.triangulate_pair = measured
    try:
        slam = Slam(seq.intrinsics, cfg)
        for i in range(args.frames or len(seq)):
            slam.track(to_gray(seq[i].rgb), seq.timestamps[i])
    finally:
        lm.triangulate_pair = plain
    if not pairs:
        return
    ratio = np.array([p[2] for p in pairs])
    print("\n| baseline / depth | pairs | new points | map / true depth: median over the points |"
          " median over the pairs |")
    print("| --- | --- | --- | --- | --- |")
    for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
        sel = [p for p, x in zip(pairs, ratio, strict=True) if lo <= x < hi and p[3].size]
        if sel:
            pts = np.concatenate([p[3] for p in sel])
            print(f"| {lo:.2f}-{hi:.2f} | {len(sel)} | {pts.size} | {np.median(pts):.3f} | "
                  f"{np.median([np.median(p[3]) for p in sel]):.3f} |")


if __name__ == "__main__":
    main()
