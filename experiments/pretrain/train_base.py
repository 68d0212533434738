"""Start or resume the gr_jax_base pretraining run (a thin driver over `gr_jax.models.pretrain`).

    python experiments/pretrain/train_base.py --out /work/runs/pretrain_base            # start
    python experiments/pretrain/train_base.py --out /work/runs/pretrain_base --resume   # resume
    gr-jax pretrain --out /work/runs/pretrain_base --resume --name gr_jax_base          # same

The recipe is experiments/pretrain/gr_jax_base.yaml, read by `PretrainConfig.from_dict`, which
knows the base network's `net.arch: resnet_convex` section (the config-validating
`gr-jax pretrain --config` checks `net` against the small network's fields). A resumed run
keeps its saved config; --steps N stretches its cosine schedule to N steps; --set KEY=VALUE
changes a setting, also of a resumed run (`--set ema_decay=0.999 --set augment.grayscale=0.3`;
not the network, the data or their order).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import yaml

from gr_jax.models.commands import set_overrides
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
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a recipe setting (YAML value; augment.X for augmentation)")
    p.add_argument("--init-from", help="start from this model's weights (sets init_from)")
    args = p.parse_args()
    cfg = None if args.resume else PretrainConfig.from_dict(
        yaml.safe_load(Path(args.config).read_text()))
    if args.init_from:
        if cfg is None:
            p.error("--init-from starts a run; a resumed run keeps its saved config")
        cfg = dataclasses.replace(cfg, init_from=args.init_from)
    try:
        overrides = set_overrides(args.set)
    except ValueError as e:
        p.error(str(e))
    model = pretrain(args.out, cfg, resume=args.resume, steps=args.steps,
                     overrides=overrides, name="gr_jax_base",
                     evaluate_test=not args.no_test)
    if model is not None:
        print(model.manifest["training"]["steps"], "steps;", Path(args.out) / "gr_jax_base")


if __name__ == "__main__":
    main()
