"""`gr-jax pretrain`: supervised pretraining of the depth network on the synthetic train split."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gr_jax.cli_config import add_check, add_config_args, positive_int


def _pretrain_config():
    from gr_jax.models.pretrain import PretrainConfig

    return PretrainConfig()


def _check_resume(args: argparse.Namespace) -> None:
    if args.resume and args.config:
        raise ValueError("--config: a resumed run keeps its saved config (--set may change "
                         "settings that do not define its state or data); drop it or start a "
                         "new run in another --out")


def set_overrides(items) -> dict:
    """--set KEY=VALUE items (values parsed as YAML, KEY dotted for nested sections) as a
    nested dict of `pretrain(overrides=...)`."""
    import yaml

    out: dict = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        *parents, leaf = key.strip().split(".")
        node = out
        for k in parents:
            node = node.setdefault(k, {})
        node[leaf] = yaml.safe_load(value)
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("pretrain", help="pretrain the depth network on the synthetic train split",
                       description=__doc__)
    p.add_argument("--out", required=True, help="run folder (state, history, final model)")
    p.add_argument("--steps", type=positive_int,
                   help="total training steps (default: the config's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    add_check(p, _check_resume)
    add_config_args(p, _pretrain_config, "YAML/JSON file of PretrainConfig fields (nested "
                    "'net', 'augment'), e.g. experiments/pretrain/gr_jax_small.yaml; "
                    "--config not with --resume; --set with --resume changes a setting of "
                    "the run (e.g. --set ema_decay=0.999), not its network, data or order")
    p.add_argument("--stop-at", type=positive_int, help="checkpoint and stop after this step")
    p.add_argument("--name", default=None, help="model name of the exported files "
                   "(OUT/NAME.msgpack + OUT/NAME.json; default gr_jax_base for a --config with the "
                   "base network, else gr_jax_small)")
    p.add_argument("--no-test", action="store_true",
                   help="skip the final evaluation on the test split")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gr_jax.cli_config import config_from_args
    from gr_jax.eval.report import format_table
    from gr_jax.models.base_network import BaseNetConfig
    from gr_jax.models.depth_model import SMALL_MODEL
    from gr_jax.models.pretrain import pretrain

    cfg = config_from_args(args) if not args.resume and (args.config or args.set) else None
    overrides = set_overrides(args.set) if args.resume else None
    base = cfg is not None and isinstance(cfg.net, BaseNetConfig)
    name = args.name or ("gr_jax_base" if base else SMALL_MODEL)
    model = pretrain(args.out, cfg, resume=args.resume, steps=args.steps, stop_at=args.stop_at,
                     overrides=overrides, name=name, evaluate_test=not args.no_test,
                     progress=not args.no_progress)
    if model is None:
        print(json.dumps({"out": args.out, "stopped_at": args.stop_at}))
        return 0
    rows = [{"split": split, "sequence": seq, **{k: m["raw"][k] for k in
                                                 ("abs_rel", "rmse", "delta1")},
             "abs_rel_median_scaled": m["median_scaled"]["abs_rel"], "frames": m["frames"]}
            for split in ("val", "test") for seq, m in model.manifest["metrics"][split].items()]
    print(format_table(rows, ["split", "sequence", "abs_rel", "rmse", "delta1",
                              "abs_rel_median_scaled", "frames"]))
    print(json.dumps({"out": args.out, "model": str(Path(args.out) / name),
                      "steps": model.manifest["training"]["steps"],
                      "wall_s": model.manifest["training"]["wall_s"]}))
    return 0
