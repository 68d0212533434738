"""How much of bench_tsdf's gr_jax integration pass was the fresh pool's zeroing (2026-12-25).

    cd benchmarks && ../.venv/bin/python bench_tsdf_pool_wait.py [--reps 10]

Times three passes over the bench's 100 frames, interleaved, in one process:
- `no_wait`: a fresh `TSDFFusion`, then the clock, as bench_tsdf did before 2026-12-25. Its
  pool of 20000 blocks (205 MB) is zeroed asynchronously and runs on into the pass.
- `wait`: the same, with the clock started once the pool is ready (bench_tsdf now).
- `step`: the jitted step alone on the same numpy frames (no driver).

Prints JSON: median frames/s of each and every pass. A timing, not a test: run it on a quiet
machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from bench_tsdf import DEPTH_MAX, POOL_BLOCKS, TRUNC_VOXELS, VOXEL, synthetic_clip

from gr_jax.mapping import TSDFFusion, create_volume
from gr_jax.mapping import integration as ig


def fusion_pass(frames, K, wait: bool) -> float:
    fusion = TSDFFusion(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX,
                        capacity_blocks=POOL_BLOCKS)
    if wait:
        fusion.volume.voxels.block_until_ready()
    t0 = time.perf_counter()
    for depth, rgb, T in frames:
        fusion.integrate(depth, rgb, T, K)
    fusion.volume.tsdf.block_until_ready()
    return time.perf_counter() - t0


def step_pass(frames, K) -> float:
    vol = create_volume(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX, capacity=POOL_BLOCKS)
    vol.voxels.block_until_ready()
    t0 = time.perf_counter()
    for depth, rgb, T in frames:
        d, c, T, k = ig.as_frame(depth, rgb, T, K)
        vol, *_ = ig.step_donated(vol, d, c, T, k, stride=2)  # TSDFFusion's stride here
    vol.voxels.block_until_ready()
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reps", type=int, default=10)
    args = p.parse_args()
    _, frames, K, _ = synthetic_clip(100)
    passes = {"no_wait": lambda: fusion_pass(frames, K, False),
              "wait": lambda: fusion_pass(frames, K, True),
              "step": lambda: step_pass(frames, K)}
    for f in passes.values():  # compile
        f()
    fps = {k: [] for k in passes}
    for _ in range(args.reps):
        for k, f in passes.items():
            time.sleep(0.3)
            fps[k].append(round(len(frames) / f(), 1))
    for k, v in fps.items():
        print(json.dumps({"pass": k, "median_fps": statistics.median(v), "fps": v,
                          "loadavg": os.getloadavg()}))


if __name__ == "__main__":
    main()
