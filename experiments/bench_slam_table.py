"""Tabulate `benchmarks/bench_slam.py` JSON lines as markdown: per sequence the ATE (tracked
fraction, maps) of flow / plain / ORB-SLAM3, the ATE on the frames two systems both tracked
(each in its largest map), and the translational RPE.

    python experiments/bench_slam_table.py experiments/results/bench_slam_s8.jsonl [more.jsonl]
"""

from __future__ import annotations

import collections
import json
import sys

NAN = float("nan")


def read(paths: list[str]) -> dict[str, dict]:
    rows: dict[str, dict] = collections.defaultdict(dict)
    for path in paths:
        for line in open(path):
            r = json.loads(line)
            if r.get("bench") == "slam" and r["case"].count("/") == 2:
                rows[r["case"]][r["metric"]] = r["value"]
    return rows


def run_cell(d: dict) -> str:
    if "ate_rmse" not in d:
        return "-"
    maps = d.get("maps", 1)
    extra = ""
    if maps and maps > 1:
        extra = (f", {maps} maps, largest {d.get('ate_rmse_largest_map', NAN):.3f} on "
                 f"{d.get('largest_map_fraction', 0):.2f}")
    return f"{d['ate_rmse']:.3f} ({d['tracked_fraction']:.2f}{extra})"


def common_cell(a: dict, b: dict, a_name: str, b_name: str) -> str:
    if f"ate_common_{b_name}" not in a:
        return "-"
    return (f"{a[f'ate_common_{b_name}']:.3f} / {b.get(f'ate_common_{a_name}', NAN):.3f} "
            f"({b.get(f'common_frames_{a_name}', 0):.2f})")


def main() -> None:
    rows = read(sys.argv[1:])
    seqs = list(dict.fromkeys(c.rsplit("/", 1)[0] for c in rows))
    print("| sequence | flow | plain | ORB-SLAM3 | flow / ORB-SLAM3, common frames | "
          "flow / plain, common frames | RPE trans flow / plain |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in seqs:
        f, p, o = (rows.get(f"{s}/{k}", {}) for k in ("flow", "plain", "orbslam3"))
        rpe = (f"{f['rpe_trans']:.4f} / {p.get('rpe_trans', NAN):.4f}" if "rpe_trans" in f
               else "-")
        print(f"| {s} | {run_cell(f)} | {run_cell(p)} | {run_cell(o)} | "
              f"{common_cell(f, o, 'flow', 'orbslam3')} | {common_cell(f, p, 'flow', 'plain')} "
              f"| {rpe} |")


if __name__ == "__main__":
    main()
