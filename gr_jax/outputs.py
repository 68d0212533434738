"""The output folder of `gr-jax run / refine / demo / slam` (docs/design.md's contract).

`metrics.json` marks a finished run: `start_output` removes a stale one before anything else
is written, and `write_metrics` writes it last, atomically (temporary file + rename), so a run
that crashes never leaves a folder that looks complete.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gr_jax.data.files import write_depth
from gr_jax.geometry.poses_np import quat_from_pose

METRICS = "metrics.json"


def start_output(out: str | Path) -> Path:
    """Create `out` (and parents) and remove a metrics.json left by an earlier run."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder; pass a folder path")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"--out {out}: cannot create the folder ({e.strerror})") from None
    for stale in (out / METRICS, out / (METRICS + ".tmp")):
        stale.unlink(missing_ok=True)
    return out


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None  # JSON has no NaN / inf
    return x


def write_metrics(out: str | Path, metrics: dict) -> Path:
    """Write metrics.json last and atomically; non-finite numbers become null."""
    path = Path(out) / METRICS
    tmp = path.with_name(METRICS + ".tmp")
    tmp.write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path


def write_tum_trajectory(path: str | Path, stamps: np.ndarray, T_wc: np.ndarray) -> int:
    """TUM `t tx ty tz qx qy qz qw` (T_wc), one line per frame with a finite pose; returns
    the number of lines written."""
    T_wc = np.asarray(T_wc, np.float64)
    ok = np.isfinite(T_wc).all((1, 2))
    trans, quat = quat_from_pose(T_wc[ok], "xyzw") if ok.any() else (np.zeros((0, 3)),) * 2
    with open(path, "w") as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw (T_wc)\n")
        for ts, p, q in zip(np.asarray(stamps)[ok], trans, quat, strict=True):
            fh.write(f"{ts:.6f} " + " ".join(f"{v:.9f}" for v in (*p, *q)) + "\n")
    return int(ok.sum())


def write_depth_pngs(out: str | Path, stamps: np.ndarray, depths, progress: bool = True) -> Path:
    """depth/<timestamp>.png: one 16-bit PNG per frame, metres x 5000 (TUM)."""
    folder = Path(out) / "depth"
    folder.mkdir(parents=True, exist_ok=True)
    for ts, d in tqdm(zip(stamps, depths, strict=True), total=len(stamps), desc="depth PNGs",
                      disable=not progress, leave=False):
        write_depth(folder / f"{float(ts):.6f}.png", d, 5000.0)
    return folder
