"""Result tables in markdown and CSV: one formatter used by every experiment."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence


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
