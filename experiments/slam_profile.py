"""Where a SLAM run's time goes: seconds and calls of the system's main steps (train/val).

    python experiments/slam_profile.py val/fast
    python experiments/slam_profile.py val/fast --set slam.scale_prior_gate=0

Runs the SLAM (synchronous local mapping) over a synthetic sequence and prints, for each of
`Slam`'s steps below, how often it ran and its wall time in total (a step's time includes the
steps it calls: `_track` holds `_insert_keyframe`, which holds `_keyframe_prior` and local
mapping). The first call of the depth network compiles it (about a second), counted in
`_keyframe_prior`. One process, one run: on a busy machine the seconds are upper bounds.
"""

from __future__ import annotations

import collections
import os
import time

from _slam_cli import sequence_parser, settings_and_sequence  # experiments/ beside this script

from gr_jax.slam import Slam
from gr_jax.slam import system as slam_system
from gr_jax.slam.frontend import to_gray

STEPS = ("_initialize", "_track", "_insert_keyframe", "_keyframe_prior", "_relocalize",
         "_try_align", "_step_bridge")


def main() -> None:
    p = sequence_parser(__doc__.split("\n")[0])
    args = p.parse_args()
    root, seq = settings_and_sequence(p, args)
    seconds, calls = collections.Counter(), collections.Counter()
    originals = {name: getattr(slam_system.Slam, name) for name in STEPS}

    def timed(name, f):
        def run(self, *a, **k):
            t = time.perf_counter()
            try:
                return f(self, *a, **k)
            finally:
                seconds[name] += time.perf_counter() - t
                calls[name] += 1
        return run

    for name, f in originals.items():
        setattr(slam_system.Slam, name, timed(name, f))
    try:
        slam = Slam(seq.intrinsics, root.slam)
        n = args.frames or len(seq)
        grays = [to_gray(seq[i].rgb) for i in range(n)]
        t0 = time.perf_counter()
        for i in range(n):
            slam.track(grays[i], seq.timestamps[i])
        total = time.perf_counter() - t0
    finally:
        for name, f in originals.items():
            setattr(slam_system.Slam, name, f)
    print(f"{args.sequence}: {n} frames, {total:.2f} s in track(), load average at the end "
          f"{os.getloadavg()}")
    print("| step | calls | seconds |")
    print("| --- | --- | --- |")
    for name in STEPS:
        print(f"| {name} | {calls[name]} | {seconds[name]:.2f} |")


if __name__ == "__main__":
    main()
