"""`gr-jax refine`: online depth refinement over one sequence (oracle or file poses), depth
and trajectory metrics, no mesh."""

from __future__ import annotations

import argparse
import json

from gr_jax.cli_config import add_config_args, add_sequence_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("refine", help="refine the depth model online over a sequence",
                       description=__doc__)
    add_sequence_args(p)
    p.add_argument("--out", required=True, help="output folder")
    add_config_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gr_jax.commands import execute
    from gr_jax.eval.report import format_table

    m = execute(args, args.sequence, mesh=False)
    if m["depth"] is not None:
        rows = [{"depth": k, **m["depth"][k]} for k in ("pretrained", "refined")]
        print(format_table(rows, ["depth", "abs_rel", "rmse", "delta1"]))
    print(json.dumps({"out": str(args.out), **m["refine_stats"]}))
    return 0
