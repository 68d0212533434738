"""Oracle-pose refinement on the synthetic benchmark: pretrained vs refined, per config row.

    python experiments/refine_oracle.py --split test --configs paper no_consistency
    python experiments/refine_oracle.py --split val --configs paper --set refine.lr=3e-4
        [--sequences mav]  # val has six sequences since 2026-12-22 (it was mav alone)

Writes experiments/results/refine_oracle_<split>.{md,csv,json}; with --out, also each run's
depth PNGs and metrics.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from gr_jax.config import load_config
from gr_jax.data import SliceSequence
from gr_jax.data.synthetic import list_sequences, load_sequence
from gr_jax.eval.report import format_table
from gr_jax.models.depth_model import DepthModel
from gr_jax.pipeline import run_pipeline

HERE = Path(__file__).resolve().parent


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--split", default="test")
    p.add_argument("--sequences", nargs="*", help="default: every sequence of the split")
    p.add_argument("--configs", nargs="*", default=["paper"], help="names in experiments/configs")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override applied to every config (repeat for several)")
    p.add_argument("--max-frames", type=int, help="use only the first N frames of each sequence")
    p.add_argument("--out", help="folder for per-run outputs")
    p.add_argument("--tag", default="", help="suffix of the result files")
    args = p.parse_args()
    names = args.sequences or list_sequences(args.split)
    rows, runs = [], []
    for name in names:
        seq = load_sequence(args.split, name)
        if args.max_frames:
            seq = SliceSequence(seq, 0, args.max_frames)
        for cname in args.configs:
            cfg = load_config(HERE / "configs" / f"{cname}.yaml", args.set)
            model = DepthModel.load(cfg.model)
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(args.out) / cname / name if args.out else Path(tmp)
                run = run_pipeline(seq, model, cfg, out, mesh=False)
            m = run["depth"]
            for kind in ("pretrained", "refined"):
                rows.append({"sequence": name, "config": cname, "depth": kind,
                             "frames": run["frames"],
                             **{k: m[kind][k] for k in ("abs_rel", "rmse", "delta1")}})
            rows[-1]["ratio"] = m["refined"]["abs_rel"] / m["pretrained"]["abs_rel"]
            rows[-1]["kf_steps"] = run["refine_stats"].get("keyframe_steps", 0)
            rows[-1]["frame_steps"] = run["refine_stats"].get("frame_steps", 0)
            rows[-1]["s_per_frame"] = run["runtime"]["refine_s"] / run["frames"]
            runs.append({"sequence": name, "config": cname, "metrics": m,
                         "stats": run["refine_stats"], "wall_s": run["runtime"]["refine_s"]})
            print(format_table(rows[-2:]), flush=True)
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    stem = res / f"refine_oracle_{args.split}{args.tag}"
    cols = ["sequence", "config", "depth", "frames", "abs_rel", "rmse", "delta1", "ratio",
            "kf_steps", "frame_steps", "s_per_frame"]
    cmd = "python experiments/refine_oracle.py " + " ".join(
        [f"--split {args.split}", "--configs " + " ".join(args.configs)]
        + [f"--set {item}" for item in args.set]  # one --set per item, as argparse takes them
        + ([f"--max-frames {args.max_frames}"] if args.max_frames else [])
        + (["--sequences " + " ".join(args.sequences)] if args.sequences else []))
    stem.with_suffix(".md").write_text(f"`{cmd}`\n\n" + format_table(rows, cols))
    stem.with_suffix(".csv").write_text(format_table(rows, cols, fmt="csv"))
    stem.with_suffix(".json").write_text(json.dumps(runs, indent=2) + "\n")
    print(format_table(rows, cols))


if __name__ == "__main__":
    main()
