"""`gr-jax refine`: online depth refinement over one sequence (oracle or file poses)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gr_jax.eval.report import format_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("refine", help="refine the depth model online over a sequence",
                       description=__doc__)
    p.add_argument("sequence", help="dataset folder (TUM/EuRoC/ScanNet) or synthetic:SPLIT/NAME")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--config", help="YAML config (see experiments/configs/)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="config overrides, e.g. refine.lr=1e-4 losses.consistency_reduce=mean")
    p.add_argument("--trajectory", help="TUM trajectory file instead of ground-truth poses")
    p.add_argument("--points", help=".npy [M, 3] world map points (with --trajectory)")
    p.add_argument("--frames", type=int, help="synthetic only: number of frames")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gr_jax.config import load_config
    from gr_jax.data import open_sequence
    from gr_jax.models.depth_model import DepthModel
    from gr_jax.refine.inputs import trajectory_frames
    from gr_jax.refine.run import refine_sequence, score, write_outputs

    cfg = load_config(args.config, args.set)
    kw = {"num_frames": args.frames} if args.frames and args.sequence.startswith("synthetic:") \
        else {}
    seq = open_sequence(args.sequence, **kw)
    model = DepthModel.load(cfg.model)
    frames = None
    if args.trajectory:
        frames = trajectory_frames(seq, model.input_size, args.trajectory, args.points,
                                   cfg.refine.max_map_points)
    result = refine_sequence(seq, model, cfg, frames)
    metrics = score(seq, result)
    write_outputs(Path(args.out), seq, result, metrics, cfg)
    if metrics["refined"] is not None:
        rows = [{"depth": k, **metrics[k]} for k in ("pretrained", "refined")]
        print(format_table(rows, ["depth", "abs_rel", "rmse", "delta1"]))
    print(json.dumps({"out": str(args.out), **result["stats"]}))
    return 0
