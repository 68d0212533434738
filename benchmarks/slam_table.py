"""Markdown table of a `bench_slam.py` run: one row per sequence and system.

    cd benchmarks && ../.venv/bin/python bench_slam.py > slam.jsonl
    ../.venv/bin/python slam_table.py slam.jsonl

Columns: tracked fraction, ATE RMSE (Sim3), ATE over the largest map, maps, new maps placed in
an earlier one by motion (the bridge) and by relocalisation (gr_jax only), RPE (1 frame),
tracking frames/s, whole-system frames/s (tracking and local mapping, end to end) and mean /
median local-mapping seconds per keyframe, with the load per core
at which each row was measured (above 1 the rates are upper bounds of the cost).
A second table compares each pair of systems on the frames both tracked (their largest maps).

    ../.venv/bin/python slam_table.py seed0.jsonl seed1.jsonl seed2.jsonl

With several files (runs of the same sequences, e.g. `bench_slam.py --dither SEED`), one table
instead: per sequence and system, the whole-run ATE and tracked fraction of every run and the
median ATE (a monocular run moves by tens of percent on a one-bit change, so one run is one
sample). Dither seeds line up as samples of one row; a `--camera SEED` run is another
condition, its rows (`name[cameraSEED]`) kept apart.
"""

from __future__ import annotations

import json
import re
import statistics
import sys
from collections import defaultdict

COLUMNS = [("tracked_fraction", "tracked", "{:.3f}"), ("ate_rmse", "ATE (m)", "{:.3f}"),
           ("ate_rmse_largest_map", "ATE largest map (m)", "{:.3f}"), ("maps", "maps", "{}"),
           ("placed_by_motion", "placed by motion", "{}"),
           ("placed_by_relocalisation", "by relocalisation", "{}"),
           ("rpe_trans", "RPE (m)", "{:.4f}"), ("rpe_rot", "RPE (deg)", "{:.2f}"),
           ("track_fps", "track fps", "{:.1f}"), ("system_fps", "system fps", "{:.1f}"),
           ("keyframe_s", "mapping s/KF mean", "{:.2f}"),
           ("keyframe_median_s", "median", "{:.2f}"), ("keyframes", "KFs", "{}")]
SYSTEMS = {"flow": "gr_jax flow", "plain": "gr_jax plain", "flow_threads": "gr_jax flow, threads",
           "orbslam3": "ORB-SLAM3"}


def read_rows(path: str) -> dict[tuple[str, str], dict]:
    """{(sequence, system): {metric: value, "load": highest load per core}} of one run."""
    rows: dict[tuple[str, str], dict] = defaultdict(dict)
    for line in open(path):
        if not line.startswith("{"):
            continue
        r = json.loads(line)
        if r.get("bench") != "slam" or r["case"].count("/") != 2:
            continue
        seq, _, system = r["case"].rpartition("/")
        rows[(seq, system)][r["metric"]] = r["value"]
        rows[(seq, system)]["load"] = max(rows[(seq, system)].get("load", 0),
                                          r.get("load_per_core", 0))
    return rows


def across_runs(paths: list[str]) -> None:
    """The several-files table (see the module docstring)."""
    runs = [read_rows(p) for p in paths]
    cells: dict[tuple[str, str], list] = defaultdict(lambda: [None] * len(runs))
    for k, rows in enumerate(runs):
        for (seq, system), m in rows.items():
            cells[(re.sub(r"\[dither\d+\]$", "", seq), system)][k] = m
    print("| sequence | system | " + " | ".join(f"run {k + 1}: ATE (m) / tracked"
                                               for k in range(len(runs)))
          + " | median ATE (m) |")
    print("| --- " * (len(runs) + 3) + "|")
    for (seq, system), ms in cells.items():
        has = [m is not None and isinstance(m.get("ate_rmse"), (int, float)) for m in ms]
        ates = [m["ate_rmse"] for m, h in zip(ms, has, strict=True) if h]
        ran = sum(m is not None for m in ms)
        # a run without an ATE (too few frames tracked) is named, and the median says how many
        # runs it is over, so a lost run does not pass for a good one
        median = "" if not ates else f"{statistics.median(ates):.3f}" + (
            f" ({len(ates)} of {ran} runs)" if len(ates) < ran else "")
        print(f"| {seq} | {SYSTEMS.get(system, system)} | " + " | ".join(
            f"{m['ate_rmse']:.3f} / {m.get('tracked_fraction', float('nan')):.3f}" if h
            else "no ATE" if m is not None else "" for m, h in zip(ms, has, strict=True))
            + f" | {median} |")


def main() -> None:
    if len(sys.argv) > 2:
        across_runs(sys.argv[1:])
        return
    rows = read_rows(sys.argv[1])
    print("| sequence | system | " + " | ".join(c[1] for c in COLUMNS) + " | load/core |")
    print("| --- " * (len(COLUMNS) + 3) + "|")
    for (seq, system), m in rows.items():
        cells = [fmt.format(m[k]) if isinstance(m.get(k), (int, float)) else ""
                 for k, _, fmt in COLUMNS]
        print(f"| {seq} | {SYSTEMS.get(system, system)} | " + " | ".join(cells)
              + f" | {m['load']:.1f} |")
    pairs = []
    for (seq, system), m in rows.items():
        for k, v in m.items():
            other = k.removeprefix("ate_common_")
            if k.startswith("ate_common_") and (seq, other) in rows \
                    and list(rows).index((seq, system)) < list(rows).index((seq, other)):
                pairs.append((seq, system, other, m[f"common_frames_{other}"], v,
                              rows[(seq, other)][f"ate_common_{system}"]))
    if pairs:
        print("\nOn the frames both systems tracked (each in its largest map):\n")
        print("| sequence | systems A / B | shared frames | ATE A (m) | ATE B (m) |")
        print("| --- | --- | --- | --- | --- |")
        for seq, x, y, frac, ex, ey in pairs:
            print(f"| {seq} | {SYSTEMS.get(x, x)} / {SYSTEMS.get(y, y)} | {frac:.2f} | "
                  f"{ex:.3f} | {ey:.3f} |")


if __name__ == "__main__":
    main()
