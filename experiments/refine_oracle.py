"""Oracle-pose refinement on the synthetic benchmark: pretrained vs refined, per config row.

    python experiments/refine_oracle.py --split test --configs paper no_consistency
    python experiments/refine_oracle.py --split val --configs paper --set refine.lr=3e-4

Writes experiments/results/refine_oracle_<split>.{md,csv,json}; with --out, also each run's
depth PNGs and metrics.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gr_jax.config import load_config
from gr_jax.data import SliceSequence
from gr_jax.data.synthetic import list_sequences, load_sequence
from gr_jax.eval.report import format_table
from gr_jax.models.depth_model import DepthModel
from gr_jax.refine.run import refine_sequence, score, write_outputs

HERE = Path(__file__).resolve().parent


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--split", default="test")
    p.add_argument("--sequences", nargs="*", help="default: every sequence of the split")
    p.add_argument("--configs", nargs="*", default=["paper"], help="names in experiments/configs")
    p.add_argument("--set", nargs="*", default=[], help="overrides applied to every config")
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
            result = refine_sequence(seq, model, cfg)
            m = score(seq, result)
            if args.out:
                write_outputs(Path(args.out) / cname / name, seq, result, m, cfg)
            for kind in ("pretrained", "refined"):
                rows.append({"sequence": name, "config": cname, "depth": kind,
                             "frames": len(result["index"]),
                             **{k: m[kind][k] for k in ("abs_rel", "rmse", "delta1")}})
            rows[-1]["ratio"] = m["refined"]["abs_rel"] / m["pretrained"]["abs_rel"]
            rows[-1]["kf_steps"] = result["stats"].get("keyframe_steps", 0)
            rows[-1]["frame_steps"] = result["stats"].get("frame_steps", 0)
            rows[-1]["s_per_frame"] = result["wall_s"] / len(result["index"])
            runs.append({"sequence": name, "config": cname, "metrics": m,
                         "stats": result["stats"], "wall_s": result["wall_s"]})
            print(format_table(rows[-2:]), flush=True)
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    stem = res / f"refine_oracle_{args.split}{args.tag}"
    cols = ["sequence", "config", "depth", "frames", "abs_rel", "rmse", "delta1", "ratio",
            "kf_steps", "frame_steps", "s_per_frame"]
    cmd = "python experiments/refine_oracle.py " + " ".join(
        [f"--split {args.split}", "--configs " + " ".join(args.configs)]
        + (["--set " + " ".join(args.set)] if args.set else [])
        + ([f"--max-frames {args.max_frames}"] if args.max_frames else [])
        + (["--sequences " + " ".join(args.sequences)] if args.sequences else []))
    stem.with_suffix(".md").write_text(f"`{cmd}`\n\n" + format_table(rows, cols))
    stem.with_suffix(".csv").write_text(format_table(rows, cols, fmt="csv"))
    stem.with_suffix(".json").write_text(json.dumps(runs, indent=2) + "\n")
    print(format_table(rows, cols))


if __name__ == "__main__":
    main()
