"""What tracking did at each frame of a stretch (train/val): a table of the frame's state, the
point counts of each tracking stage it went through, and the map's keyframes and points.

    python experiments/slam_trace.py "train/room_044:300@exp0.012@furnished" --from 140 --to 150
    python experiments/slam_trace.py val/fast --from 80 --to 95 --set slam.flow_prior=false

Per frame of [--from, --to]: `state` after the frame; `stages`, each tracking step it ran, in
the order they finished (a step's inner pose optimisation comes before it), with its count:
`flow`, the features tied through the flow prior, and how many of them (at most N_f) give
the first pose; `pose ... (flow_pose)`, that pose's inliers; `motion`, the constant-velocity
window search's matches; `reference`, the reference keyframe's brute-force matches; `pose`,
the inliers of a pose optimisation; `local_map`, the inliers after local-map tracking;
`relocalize`, the inliers of relocalisation and the local-map tracking after it (its own
pose steps are not listed). Then `tracked` (TrackResult.n_tracked), and `keyframes` and valid
`points` in the current map (a `+` where the keyframe count grew). A backfill of earlier
frames run at this frame lists its pose steps in this frame's row. The run is the SLAM's
own, with synchronous local mapping (slam.threads is set false); this only listens.
"""

from __future__ import annotations

import numpy as np
from _slam_cli import sequence_parser, settings_and_sequence  # experiments/ beside this script

from gr_jax.slam import Slam, TrackingState
from gr_jax.slam import system as slam_system
from gr_jax.slam import tracking as trk
from gr_jax.slam.frontend import to_gray


def main() -> None:
    p = sequence_parser(__doc__.split("\n")[0])
    p.add_argument("--from", dest="lo", type=int, default=0, help="first frame to print")
    p.add_argument("--to", dest="hi", type=int, default=None, help="last frame to print")
    args = p.parse_args()
    root, seq = settings_and_sequence(p, args, after=("slam.threads=false",))
    n = min(args.frames or len(seq), len(seq))
    hi = n - 1 if args.hi is None else min(args.hi, n - 1)
    if not 0 <= args.lo <= hi:
        p.error(f"--from {args.lo} --to {args.hi}: expected 0 <= from <= to, within the "
                f"{n} frames")
    stages: list[str] = []
    patched: list[tuple[object, str, object]] = []

    def listen(owner, name: str, label: str, count) -> None:
        f = getattr(owner, name)

        def run(*a, **k):
            out = f(*a, **k)
            stages.append(f"{label} {count(out, a, k)}")
            return out

        patched.append((owner, name, f))
        setattr(owner, name, run)

    try:
        listen(trk, "track_flow", "flow",
               lambda out, a, k: f"{int((a[1].point_ids >= 0).sum())} ({len(out)} to the pose)")
        listen(trk, "track_motion_model", "motion", lambda out, a, k: out)
        listen(trk, "track_reference", "reference", lambda out, a, k: out)
        listen(slam_system, "optimize_frame", "pose",
               lambda out, a, k: f"{out}" if k.get("pose_only") is None else f"{out} (flow_pose)")
        listen(slam_system.Slam, "_track_local_map", "local_map", lambda out, a, k: out)
        listen(slam_system.Slam, "_relocalize", "relocalize", lambda out, a, k: out)
        slam = Slam(seq.intrinsics, root.slam)
        print("| frame | state | stages | tracked | keyframes | points |")
        print("| --- | --- | --- | --- | --- | --- |")
        before = 0
        for i in range(hi + 1):
            stages.clear()
            r = slam.track(to_gray(seq[i].rgb), seq.timestamps[i])
            k = len(slam.map.keyframes)
            if i >= args.lo:
                made = "+" if k > before else ""
                print(f"| {i} | {r.state.name} | {', '.join(stages) or '-'} | {r.n_tracked} | "
                      f"{k}{made} | {slam.map.n_points} |")
            before = k
    finally:
        for owner, name, f in reversed(patched):
            setattr(owner, name, f)
    ok = slam.trajectory()[2] == TrackingState.OK
    print(f"\n{args.sequence}: frames {args.lo}-{hi} above; of frames 0-{hi}, tracked "
          f"{np.mean(ok):.3f}")


if __name__ == "__main__":
    main()
