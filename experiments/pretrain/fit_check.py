"""Does a depth model fit the rooms it was trained on? Median-scaled and raw AbsRel of a model
on four sets, all at the network's resolution: train-split rooms rendered as its last stage
rendered them (clips of that stage's length: a clip's camera path and sensor depend on its
length), the first domain-randomised rooms, randomised rooms no stage saw, and val (every
5th frame of the six sequences, pooled: longer sequences weigh more). Each line says whether
the model's last stage trained on the set (`trained_on`, from its manifest's pretrain_config).

    python experiments/pretrain/fit_check.py [--model gr_jax_base] [--rooms 24] [--unseen 6000]

A network that fits its training rooms far better than new ones lacks variety (more rooms
help); one that fits them little better is short of capacity or optimisation steps (more
rooms do not). Randomised rooms: their 16 views each; split rooms: 16 frames of each of 8 (every
6th of the 48); range 0.1-10 m, median scaling per frame. One JSON object per set.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from gr_jax.data import synthetic
from gr_jax.data.synthetic.randomize import MixedSource, RandomizedSource
from gr_jax.eval.depth_metrics import depth_metrics
from gr_jax.models.depth_model import DepthModel
from gr_jax.models.evaluate import predict_frames
from gr_jax.models.pretrain import load_frames


def scores(model: DepthModel, rgb: np.ndarray, gt: np.ndarray) -> dict:
    pred = predict_frames(model.predict, rgb)
    kw = dict(min_depth=0.1, max_depth=10.0)
    raw = depth_metrics(pred, gt, **kw)
    med = depth_metrics(pred, gt, median_scaling=True, **kw)
    return {"frames": len(rgb), "abs_rel": round(raw["abs_rel"], 4),
            "abs_rel_median": round(med["abs_rel"], 4), "delta1_median": round(med["delta1"], 4)}


def training_setup(model: DepthModel) -> dict:
    """How the model's last training stage read its data (its manifest's pretrain_config):
    the source, the randomised rooms it held (earlier stages are not read: for the shipped
    gr_jax_base every stage's rooms lie within its last's) and the frames of each
    train-split room."""
    cfg = model.manifest.get("training", {}).get("pretrain_config", {})
    source = cfg.get("train_data") or "synthetic"  # early manifests: the 48-room split alone
    first = int(cfg.get("train_first", 0))
    rooms = range(first, first + int(cfg.get("train_sequences", 0))) \
        if source in ("randomized", "mixed") else range(0)
    split = int(cfg.get("mixed_split_frames", 80)) if source == "mixed" \
        else int(cfg.get("train_frames", 80))
    return {"source": source, "rooms": rooms, "split_frames": split,
            "split_trained": source in ("synthetic", "mixed")}


def split_training_frames(model: DepthModel, names: list[str], per_room: int = 16) -> tuple:
    """The train-split rooms as the model's last stage rendered them: clips of its length
    (a clip's trajectory and sensor depend on its length) at the network's resolution,
    per_room frames of each."""
    net, setup = model.network.config, training_setup(model)
    n = setup["split_frames"]
    src = MixedSource(1, 1, split_frames=n)
    return load_frames(src, "train", names, net.height, net.width, None,
                       stride=max(n // per_room, 1))


def val_frames(model: DepthModel) -> tuple:
    """Every 5th frame of each val sequence at the network's resolution (as pretraining
    validates)."""
    net = model.network.config
    return load_frames(synthetic, "val", synthetic.list_sequences("val"), net.height,
                       net.width, None, stride=5)


def randomized_frames(model: DepthModel, rooms: int, first: int) -> tuple:
    net = model.network.config
    src = RandomizedSource(rooms=rooms, views=16, first=first)
    return load_frames(src, "train", src.list_sequences("train"), net.height, net.width, None)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="gr_jax_base")
    p.add_argument("--rooms", type=int, default=24, help="randomised rooms per set")
    p.add_argument("--unseen", type=int, default=6000,
                   help="first randomised room of the second set (gr_jax_base saw 0-1599)")
    args = p.parse_args()
    try:
        model = DepthModel.load(args.model)
    except FileNotFoundError as e:  # an unknown model: one line, exit 2
        p.error(str(e))
    split_rooms = synthetic.list_sequences("train")[::6]
    setup = training_setup(model)
    seen = setup["rooms"]
    inside = lambda first: all(r in seen for r in range(first, first + args.rooms))  # noqa: E731
    sets = {f"train-split rooms ({setup['split_frames']}-frame clips)":
                (lambda: split_training_frames(model, split_rooms), setup["split_trained"]),
            f"randomised rooms 0-{args.rooms - 1}":
                (lambda: randomized_frames(model, args.rooms, 0), inside(0)),
            f"randomised rooms {args.unseen}-{args.unseen + args.rooms - 1}":
                (lambda: randomized_frames(model, args.rooms, args.unseen), inside(args.unseen)),
            "val": (lambda: val_frames(model), False)}
    for label, (frames, trained) in sets.items():
        t0 = time.perf_counter()
        rgb, gt = frames()
        print(json.dumps({"model": args.model, "set": label, "trained_on": trained,
                          **scores(model, rgb, gt),
                          "wall_s": round(time.perf_counter() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
