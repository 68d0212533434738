"""`gr-jax run` (the pipeline on any sequence) and `gr-jax demo` (a short synthetic clip)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DEMO_SEQUENCE = "synthetic:val"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output folder (metrics.json, mesh.ply, ...)")
    p.add_argument("--config", help="YAML config (see experiments/configs/)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="config overrides")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="refine depth, fuse a mesh and evaluate on a sequence")
    p.add_argument("sequence", help="dataset folder (TUM/EuRoC/ScanNet) or synthetic:SPLIT/NAME")
    p.add_argument("--trajectory", help="TUM trajectory file to use instead of ground truth")
    p.add_argument("--points", help=".npy [M, 3] world map points (with --trajectory)")
    p.add_argument("--frames", type=int, help="synthetic only: number of frames")
    _common(p)
    p.set_defaults(func=run)
    d = sub.add_parser("demo", help="the whole pipeline on a short synthetic clip")
    d.add_argument("--frames", type=int, default=90, help="clip length")
    _common(d)
    d.set_defaults(func=demo)


def _execute(sequence: str, frames: int | None, args: argparse.Namespace) -> int:
    from gr_jax.config import load_config
    from gr_jax.data import open_sequence
    from gr_jax.models.depth_model import DepthModel
    from gr_jax.pipeline import run_pipeline

    cfg = load_config(args.config, args.set)
    kw = {"num_frames": frames} if frames and sequence.startswith("synthetic:") else {}
    seq = open_sequence(sequence, **kw)
    model = DepthModel.load(cfg.model)
    m = run_pipeline(seq, model, cfg, Path(args.out), getattr(args, "trajectory", None),
                     getattr(args, "points", None))
    print((Path(args.out) / "report.md").read_text())
    print(json.dumps({"out": args.out, "wall_s": round(m["runtime"]["wall_s"], 1)}))
    return 0


def run(args: argparse.Namespace) -> int:
    return _execute(args.sequence, args.frames, args)


def demo(args: argparse.Namespace) -> int:
    from gr_jax.data.synthetic import list_sequences

    return _execute(f"{DEMO_SEQUENCE}/{list_sequences('val')[0]}", args.frames, args)
