"""Result tables in markdown and CSV (one formatter used by every experiment) and the run's
report.md."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path


def _cell(v, floatfmt: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, floatfmt)
    return str(v)


def format_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None,
                 fmt: str = "markdown", floatfmt: str = ".3f") -> str:
    """Rows of dicts -> markdown or CSV; columns default to all keys in first-seen order."""
    if columns is None:
        columns = list(dict.fromkeys(k for r in rows for k in r))
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow(["" if r.get(c) is None else r.get(c) for c in columns])
        return buf.getvalue()
    if fmt != "markdown":
        raise ValueError(f"fmt: expected markdown or csv, got {fmt!r}")
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join(" --- " for _ in columns) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r.get(c), floatfmt) for c in columns) + " |")
    return "\n".join(lines) + "\n"


DEPTH_COLUMNS = ["depth", "mae", "abs_rel", "sq_rel", "rmse", "rmse_log", "delta1", "delta2",
                 "delta3"]


def write_run_report(out: str | Path, m: Mapping, pictures: Sequence[tuple[str, str]] = (),
                     mesh_written: bool = False) -> Path:
    """report.md of a run from its metrics.json dict: depth, trajectory, mesh and runtime
    tables (a line saying why where a block is missing) and the pictures [(caption, file)]."""
    command = "run" if mesh_written else "refine"  # refine writes no mesh
    lines = [f"# gr_jax {command}: {m['sequence']} ({m['mode']} poses, {m['frames']} frames)\n"]
    if m["mode"] == "oracle":
        lines.append("Poses and map points: ground truth stands in for the SLAM (oracle mode); "
                     "`--slam` estimates them.\n")
    depth = m.get("depth")
    if depth is not None:
        rows = [{"depth": k.replace("_", " "), **depth[k]} for k in
                ("pretrained", "refined", "pretrained_median_scaled", "refined_median_scaled")]
        lines += [f"## Depth ({depth['frames']} frames with ground truth)\n",
                  format_table(rows, DEPTH_COLUMNS)]
    else:
        lines.append("Depth: no ground-truth depth, not evaluated.\n")
    traj = m.get("trajectory")
    if traj is not None:
        lines += ["## Trajectory\n", format_table([traj])]
    if m.get("mesh") is not None:
        lines += ["## Mesh\n", format_table([m["mesh"]])]
    elif mesh_written:
        lines.append("Mesh: no ground-truth mesh or point cloud (or poses to align it), not "
                     "evaluated.\n")
    lines += ["## Runtime\n", format_table([dict(m["runtime"]) | dict(m.get("refine_stats", {}))],
                                            floatfmt=".2f")]
    for caption, file in pictures:
        lines.append(f"{caption}\n\n![{caption}]({file})\n")
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines))
    return path
