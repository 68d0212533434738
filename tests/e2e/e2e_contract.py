"""Checks of one output folder against docs/design.md's "Output contract", by content."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import cv2
import numpy as np

from gr_jax.eval.depth_metrics import METRIC_NAMES, depth_metrics

TOP_KEYS = {"sequence", "mode", "frames", "depth", "trajectory", "mesh", "runtime", "config"}
DEPTH_BLOCKS = ("pretrained", "refined", "pretrained_median_scaled", "refined_median_scaled")
TRAJ_KEYS = {"source", "ate_rmse", "rpe_trans", "rpe_rot_deg", "align", "scale",
             "tracked_frames", "lost_frames", "scale_alignment"}
MESH_KEYS = {"accuracy", "completeness", "fscore", "tau"}
# A 16-bit PNG at metres x 5000 rounds depth to 0.1 mm; metrics of the decoded PNGs agree with
# metrics of the float depth to about that over depths of ~1-5 m (relative 1e-4) -- 1e-3 leaves
# room for the delta thresholds, where a pixel on the 1.25 boundary may flip (1 px of 12288).
PNG_METRIC_RTOL = 1e-3


def metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def check_metrics(m: dict, *, mode: str, frames: int, depth: bool) -> None:
    """Keys and types of metrics.json; depth blocks hold all 8 finite metrics, or null."""
    assert TOP_KEYS <= set(m), sorted(TOP_KEYS - set(m))
    assert m["mode"] == mode and m["frames"] == frames
    assert isinstance(m["sequence"], str) and m["sequence"]
    if depth:
        assert m["depth"]["frames"] == frames
        for block in DEPTH_BLOCKS:
            assert set(m["depth"][block]) == set(METRIC_NAMES), block
            for k, v in m["depth"][block].items():
                assert isinstance(v, float) and math.isfinite(v), (block, k, v)
                if k.startswith("delta"):
                    assert 0.0 <= v <= 1.0
                else:
                    assert v >= 0.0
    else:
        assert m["depth"] is None
    traj = m["trajectory"]
    assert set(traj) == TRAJ_KEYS, sorted(set(traj) ^ TRAJ_KEYS)
    assert isinstance(traj["tracked_frames"], int) and isinstance(traj["lost_frames"], int)
    assert traj["tracked_frames"] + traj["lost_frames"] == frames
    assert traj["align"] in ("se3", "sim3")
    if m["mesh"] is not None:
        assert set(m["mesh"]) == MESH_KEYS
    rt = m["runtime"]
    assert rt["wall_s"] > 0 and rt["fps"] > 0 and rt["refine_s"] > 0
    assert set(m["config"]) >= {"refine", "losses", "oracle", "tsdf", "eval", "model"}


def read_tum_lines(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """trajectory.txt -> (stamps [K], T_wc [K, 4, 4]); every non-comment line has 8 numbers."""
    from gr_jax.data.tum import read_trajectory

    rows = [ln.split() for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    assert all(len(r) == 8 for r in rows), rows[:3]
    return read_trajectory(path)


def check_depth_pngs(out: Path, stamps: np.ndarray, gt_depth: np.ndarray | None,
                     m: dict) -> np.ndarray:
    """depth/<stamp>.png for every frame, 16-bit, metres x 5000; decoded, they reproduce the
    refined depth metrics of metrics.json. Returns the decoded depth [N, H, W]."""
    names = sorted(p.name for p in (out / "depth").iterdir())
    assert names == sorted(f"{t:.6f}.png" for t in stamps)
    decoded = []
    for t in stamps:
        img = cv2.imread(str(out / "depth" / f"{t:.6f}.png"), cv2.IMREAD_UNCHANGED)
        assert img is not None and img.dtype == np.uint16 and img.ndim == 2
        assert img.max() > 0
        decoded.append(img.astype(np.float64) / 5000.0)
    decoded = np.stack(decoded)
    if gt_depth is not None:
        cfg = m["config"]["eval"]
        got = depth_metrics(decoded, gt_depth, min_depth=cfg["min_depth"],
                            max_depth=cfg["max_depth"])
        for k, v in m["depth"]["refined"].items():
            assert math.isclose(got[k], v, rel_tol=PNG_METRIC_RTOL, abs_tol=1e-4), (k, got[k], v)
    return decoded


def check_report(out: Path, m: dict) -> str:
    """report.md names the run and holds the tables; every picture it links exists."""
    text = (out / "report.md").read_text()
    command = "run" if "fuse_s" in m["runtime"] else "refine"  # refine fuses no mesh
    assert text.startswith(f"# gr_jax {command}: "), text.splitlines()[0]
    assert m["mode"] in text.splitlines()[0] and str(m["frames"]) in text.splitlines()[0]
    assert "## Trajectory" in text and "## Runtime" in text
    assert "| source |" in text and "tracked_frames" in text
    if m["depth"] is not None:
        assert "## Depth" in text and "| refined median scaled |" in text
    else:
        assert "no ground-truth depth" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert "depth.png" in links
    for link in links:
        img = cv2.imread(str(out / link))
        assert img is not None and img.size > 0, link
    return text


def check_written_last(out: Path) -> None:
    """metrics.json is the newest file in the folder (a folder without it is unfinished)."""
    last = (out / "metrics.json").stat().st_mtime_ns
    for p in out.rglob("*"):
        if p.is_file():
            assert p.stat().st_mtime_ns <= last, p
    assert not (out / "metrics.json.tmp").exists()
