"""Start or resume the gr_jax_base pretraining run (a thin driver over `gr_jax.models.pretrain`).

    python experiments/pretrain/train_base.py --out /work/runs/pretrain_base            # start
    python experiments/pretrain/train_base.py --out /work/runs/pretrain_base --resume   # resume
    gr-jax pretrain --out /work/runs/pretrain_base --resume --name gr_jax_base          # same

The recipe is experiments/pretrain/gr_jax_base.yaml, read by `PretrainConfig.from_dict`, which
knows the base network's `net.arch: resnet_convex` section (the config-validating
`gr-jax pretrain --config` checks `net` against the small network's fields). A resumed run
keeps its saved config; --steps N stretches its cosine schedule to N steps; --ema-decay D
validates and exports a moving average of the weights (also when added on resume).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import yaml

from gr_jax.models.pretrain import PretrainConfig, pretrain

RECIPE = Path(__file__).with_name("gr_jax_base.yaml")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--steps", type=int)
    p.add_argument("--config", default=str(RECIPE))
    p.add_argument("--no-test", action="store_true")
    p.add_argument("--ema-decay", type=float, help="weight averaging (sets ema_decay)")
    p.add_argument("--init-from", help="start from this model's weights (sets init_from)")
    args = p.parse_args()
    cfg = None if args.resume else PretrainConfig.from_dict(
        yaml.safe_load(Path(args.config).read_text()))
    if args.init_from:
        if cfg is None:
            p.error("--init-from starts a run; a resumed run keeps its saved config")
        cfg = dataclasses.replace(cfg, init_from=args.init_from)
    model = pretrain(args.out, cfg, resume=args.resume, steps=args.steps,
                     ema_decay=args.ema_decay, name="gr_jax_base",
                     evaluate_test=not args.no_test)
    if model is not None:
        print(model.manifest["training"]["steps"], "steps;", Path(args.out) / "gr_jax_base")


if __name__ == "__main__":
    main()
