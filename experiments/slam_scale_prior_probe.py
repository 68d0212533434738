"""What the scale prior's gate (slam.scale_prior_gate) would drop, against true depth (train/val).

    python experiments/slam_scale_prior_probe.py train/room_016:450
    python experiments/slam_scale_prior_probe.py val/mav --gate 1.6 --window 50

Runs the SLAM on a synthetic sequence with keyframe prior depths from the depth network
(slam.bridge_model) but a gate too wide to fire, and records every point local mapping
triangulates: its map depth over the true depth, and over the prior's (the network's depth
times the map's prior scale, `Map.prior_scale`) in the keyframe it is made in. Per window of
frames it prints the map's scale (median map / true depth of the window's new points), the
prior's scale (median prior / true depth: equal to the map's where the network's scale holds
along the run), the share of points truly off (map / true more than --gate x off the window's
map scale), the share the gate would drop (map / prior more than --gate x off; pairs under
slam.scale_prior_gate_max_baseline only, where set; no stand-down) and how those overlap.
Settings after --set apply to the run (the gate's own included, except scale_prior_gate).
"""

from __future__ import annotations

import numpy as np
from _slam_cli import sequence_parser, settings_and_sequence  # experiments/ beside this script

import gr_jax.slam.local_mapping as lm
from gr_jax.slam import Slam
from gr_jax.slam.bridge import depth_at
from gr_jax.slam.frontend import to_gray


def main() -> None:
    p = sequence_parser(__doc__.split("\n")[0])
    p.add_argument("--gate", type=float, default=1.6, help="the gate factor judged (> 1)")
    p.add_argument("--window", type=int, default=50, help="frames a row")
    args = p.parse_args()
    if not args.gate > 1 or args.window < 1:
        p.error("--gate > 1 and --window >= 1 expected")
    # prior depths are read, and no point is ever that far off
    root, seq = settings_and_sequence(p, args, after=("slam.scale_prior_gate=1e30",))
    cfg = root.slam
    size = (seq.intrinsics.width, seq.intrinsics.height)
    rows = []
    plain = lm.add_checked_points

    def recorded(mp, kf1, kf2, i1, i2, K, c):
        before = mp.size
        short = c.scale_prior_gate_max_baseline == 0 or \
            lm.baseline_ratio(mp, kf1, kf2) < c.scale_prior_gate_max_baseline
        out = plain(mp, kf1, kf2, i1, i2, K, c)
        s = mp.prior_scale(c.scale_prior_window)
        if s is None or kf1.prior_depth is None:
            return out
        f = np.flatnonzero(kf1.point_ids >= before)
        z = (mp.xyz[kf1.point_ids[f]] - kf1.T_wc[:3, 3]) @ kf1.T_wc[:3, 2]
        true = depth_at(kf1.features.uv[f], seq[kf1.frame_index].depth, size)
        prior = kf1.prior_depth[f] * s
        rows.append(np.stack([np.full(len(f), kf1.frame_index), z / true, prior / true,
                              z / prior, np.full(len(f), short)], 1))
        return out

    lm.add_checked_points = recorded
    try:
        slam = Slam(seq.intrinsics, cfg)
        n = args.frames or len(seq)
        for i in range(n):
            slam.track(to_gray(seq[i].rgb), seq.timestamps[i])
    finally:
        lm.add_checked_points = plain
    if not rows:
        print("no points were triangulated with a prior scale")
        return
    R = np.concatenate(rows)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = R[np.isfinite(R).all(1) & (R[:, 1] > 0) & (R[:, 2] > 0)]
    g = np.log(args.gate)
    print(f"| frames | new points | map / true | prior / true | truly off {args.gate:g}x | "
          f"gate drops | drops truly off | drops right |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for lo in range(0, n, args.window):
        r = R[(R[:, 0] >= lo) & (R[:, 0] < lo + args.window)]
        if len(r) < 10:
            continue
        scale = np.median(r[:, 1])
        bad = np.abs(np.log(r[:, 1] / scale)) > g
        drop = (np.abs(np.log(r[:, 3])) > g) & (r[:, 4] > 0)
        print(f"| {lo}-{lo + args.window - 1} | {len(r)} | {scale:.3f} | "
              f"{np.median(r[:, 2]):.3f} | {bad.mean():.3f} | {drop.mean():.3f} | "
              f"{np.mean(drop & bad):.3f} | {np.mean(drop & ~bad):.3f} |")


if __name__ == "__main__":
    main()
