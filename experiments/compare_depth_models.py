"""Pretrained depth models side by side on the synthetic val / test sequences.

    python experiments/compare_depth_models.py [--models gr_jax_small gr_jax_base]
        [--splits val test] [--stride 5] [--gray] [--out experiments/results/depth_model_compare]

Per sequence (every stride-th frame at the sequence's own 320x240) and model: raw and
median-scaled AbsRel, delta1, and the edge error: median-scaled AbsRel over the pixels within
3 px (Chebyshev) of a ground-truth depth edge (a jump of > 10 % in depth between 4-neighbours,
i.e. an occlusion boundary; creases where depth is continuous do not count). Median scaling is
per frame over all valid pixels (the edge band uses the frame's scale too). Evaluation range
0.1-10 m for every model. Writes OUT.md (table) and OUT.json (all numbers). --gray feeds the
frames' grey level in all three channels, as a monochrome camera (EuRoC's) is read, into OUT_gray.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from scipy.ndimage import maximum_filter

from gr_jax.data import synthetic
from gr_jax.eval.depth_metrics import depth_metrics
from gr_jax.eval.report import format_table
from gr_jax.geometry.image import rgb_to_gray
from gr_jax.models.depth_model import DepthModel
from gr_jax.models.evaluate import predict_frames, sequence_frames

MIN_DEPTH, MAX_DEPTH = 0.1, 10.0
EDGE_JUMP = np.log(1.1)  # log-depth jump between 4-neighbours that marks a depth edge
EDGE_PX = 3


def edge_band(gt: np.ndarray, px: int = EDGE_PX, jump: float = EDGE_JUMP) -> np.ndarray:
    """[N, H, W] bool: pixels within px (Chebyshev) of a depth discontinuity of gt [N, H, W]."""
    valid = np.isfinite(gt) & (gt > 0)
    lg = np.log(np.where(valid, gt, 1.0))
    edge = np.zeros(gt.shape, bool)
    dx = (np.abs(np.diff(lg, axis=2)) > jump) & valid[:, :, 1:] & valid[:, :, :-1]
    dy = (np.abs(np.diff(lg, axis=1)) > jump) & valid[:, 1:] & valid[:, :-1]
    edge[:, :, 1:] |= dx
    edge[:, :, :-1] |= dx
    edge[:, 1:] |= dy
    edge[:, :-1] |= dy
    return maximum_filter(edge, size=(1, 2 * px + 1, 2 * px + 1)) & valid


def median_scaled(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """pred [N, H, W] scaled per frame by median(gt) / median(pred) over valid gt pixels."""
    out = np.empty_like(pred, np.float64)
    for i in range(len(pred)):
        ok = np.isfinite(gt[i]) & (gt[i] > MIN_DEPTH) & (gt[i] < MAX_DEPTH)
        out[i] = pred[i] * np.median(gt[i][ok]) / np.median(pred[i][ok])
    return out


def evaluate(model: DepthModel, rgb: np.ndarray, gt: np.ndarray) -> dict:
    pred = predict_frames(model.predict, rgb)
    kw = dict(min_depth=MIN_DEPTH, max_depth=MAX_DEPTH)
    raw = depth_metrics(pred, gt, **kw)
    med = depth_metrics(pred, gt, median_scaling=True, **kw)
    band = edge_band(gt)
    edge = depth_metrics(median_scaled(pred, gt), gt, band, **kw)
    edge_raw = depth_metrics(pred, gt, band, **kw)
    return {"abs_rel": raw["abs_rel"], "abs_rel_median": med["abs_rel"],
            "delta1": raw["delta1"], "delta1_median": med["delta1"],
            "edge_abs_rel_median": edge["abs_rel"], "edge_abs_rel": edge_raw["abs_rel"],
            "edge_fraction": float(band.mean()), "frames": len(rgb)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="+", default=["gr_jax_small", "gr_jax_base"])
    p.add_argument("--splits", nargs="+", default=["val", "test"])
    p.add_argument("--stride", type=int, default=5)
    p.add_argument("--out", default="experiments/results/depth_model_compare")
    p.add_argument("--gray", action="store_true", help="grey frames (monochrome camera)")
    args = p.parse_args()
    if args.gray:
        args.out += "_gray"
    models = {name: DepthModel.load(name) for name in args.models}
    results: dict = {}
    t0 = time.perf_counter()
    for split in args.splits:
        for seq_name in synthetic.list_sequences(split):
            rgb, gt = sequence_frames(synthetic.load_sequence(split, seq_name), args.stride)
            if args.gray:
                rgb = np.repeat(np.asarray(rgb_to_gray(rgb))[..., None], 3, -1)
            key = f"{split}/{seq_name}"
            results[key] = {m: evaluate(model, rgb, gt) for m, model in models.items()}
            print(key, json.dumps(results[key]), flush=True)
    rows = []
    for key, per_model in results.items():
        row = {"sequence": key, "frames": next(iter(per_model.values()))["frames"]}
        for metric, label in (("abs_rel", "AbsRel"), ("abs_rel_median", "AbsRel med"),
                              ("delta1", "delta1"), ("edge_abs_rel_median", "edge AbsRel med")):
            for m in args.models:
                row[f"{label} {m}"] = per_model[m][metric]
        if len(args.models) == 2:  # the target: edge error halved
            a, b = (per_model[m]["edge_abs_rel_median"] for m in args.models)
            row["edge ratio"] = b / a
        rows.append(row)
    columns = list(rows[0])
    meta = {"models": {m: {"steps": models[m].manifest.get("training", {}).get("steps"),
                           "status": models[m].manifest.get("training", {}).get("status",
                                                                                 "finished")}
                       for m in args.models},
            "stride": args.stride, "gray": args.gray, "range_m": [MIN_DEPTH, MAX_DEPTH],
            "edge": {"px": EDGE_PX, "jump": "10 % depth between 4-neighbours"},
            "wall_s": round(time.perf_counter() - t0, 1), "loadavg": os.getloadavg()}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps({"meta": meta, "results": results},
                                                   indent=1) + "\n")
    lines = [f"# Pretrained depth models: {' vs '.join(args.models)}", "",
             f"`python experiments/compare_depth_models.py --models {' '.join(args.models)}"
             f"{' --gray' if args.gray else ''}`",
             "", ("Grey input (the frames' grey level in all three channels). " if args.gray
                  else "") +
             f"Every {args.stride}th frame at 320x240, range {MIN_DEPTH}-{MAX_DEPTH} m. "
             "AbsRel med: per-frame median-scaled. Edge AbsRel med: median-scaled AbsRel "
             f"within {EDGE_PX} px of ground-truth depth edges (> 10 % jump); edge ratio: "
             "second model's over the first's.", "",
             "Models: " + "; ".join(f"{m}: {v['steps']} steps ({v['status']})"
                                    for m, v in meta["models"].items()), "",
             format_table(rows, columns), ""]
    out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
