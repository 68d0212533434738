"""Synthetic renderer throughput: compile time and frames/s along a hand-held path.

Prints one JSON object per measurement (docs/design.md). Cases: `<W>x<H>` renders every output
(rgb, depth, normal, prim_id) frame by frame; `<W>x<H>_dataset` is what `load_sequence` runs
(no normals), also with two frames in flight from two threads (`threads2`), which lets both
cores work on separate frames. `cpu_s_per_frame` (process CPU time per frame) and `load_avg`
say how busy the machine was: on a shared machine fps follows the load.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np

from gr_jax.data.synthetic import make_scene, render, synthetic_intrinsics
from gr_jax.data.synthetic.motions import handheld_trajectory


def emit(case: str, metric: str, value: float, unit: str) -> None:
    print(json.dumps({"bench": "render", "case": case, "metric": metric,
                      "value": round(float(value), 4), "unit": unit}), flush=True)


def measure(fn, poses: np.ndarray, repeats: int) -> tuple[float, float]:
    """Best (wall s, CPU s) per frame over `repeats` passes of all poses through fn."""
    best_wall, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn(poses)
        best_wall = min(best_wall, (time.perf_counter() - t) / len(poses))
        best_cpu = min(best_cpu, (time.process_time() - c) / len(poses))
    return best_wall, best_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="160x120, fewer frames")
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--frames", type=int)
    ap.add_argument("--repeats", type=int)
    args = ap.parse_args()
    w = args.width or (160 if args.quick else 320)
    h = args.height or (120 if args.quick else 240)
    frames = args.frames or (10 if args.quick else 30)
    repeats = args.repeats or (2 if args.quick else 4)
    case = f"{w}x{h}"

    scene = make_scene(9000, texture_group="test")
    intr = synthetic_intrinsics(w, h)
    traj = handheld_trajectory(np.random.default_rng(0), scene, frames / 30.0 + 1.0)
    poses = traj.poses(0.5 + np.arange(frames) / 30.0).astype(np.float32)

    def serial(normals: bool):
        def go(ps):
            for T in ps:
                jax.block_until_ready(render(scene, intr, T, normals=normals))
        return go

    def threaded(ps):
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(lambda T: jax.block_until_ready(
                render(scene, intr, T, normals=False)), ps))

    for name, normals in ((case, True), (f"{case}_dataset", False)):
        t = time.perf_counter()
        jax.block_until_ready(render(scene, intr, poses[0], normals=normals))
        emit(name, "compile_s", time.perf_counter() - t, "s")
        wall, cpu = measure(serial(normals), poses, repeats)
        emit(name, "fps", 1.0 / wall, "frames/s")
        emit(name, "cpu_s_per_frame", cpu, "s")
    wall, cpu = measure(threaded, poses, repeats)
    emit(f"{case}_dataset_threads2", "fps", 1.0 / wall, "frames/s")
    emit(f"{case}_dataset_threads2", "cpu_s_per_frame", cpu, "s")
    emit(case, "load_avg", os.getloadavg()[0], "runnable processes (1 min)")
    emit(case, "cpu_count", os.cpu_count() or 0, "cores")


if __name__ == "__main__":
    main()
