"""Does a depth model fit the rooms it was trained on? Median-scaled and raw AbsRel of a model
on four sets: train-split rooms (in every shipped model's data), the first domain-randomised
rooms (in gr_jax_base's, not in gr_jax_small's), randomised rooms no stage saw, and val; each
line says whether the model's last stage trained on the set (`trained_on`, from its manifest).

    python experiments/pretrain/fit_check.py [--model gr_jax_base] [--rooms 24] [--unseen 6000]

A network that fits its training rooms far better than val lacks variety (more rooms help);
one that fits them no better lacks capacity or optimisation steps (more rooms do not). Frames:
every 5th of the split rooms (320x240), the 16 views of each randomised room at the network's
resolution; range 0.1-10 m, median scaling per frame. Prints one JSON object per set.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from gr_jax.data import synthetic
from gr_jax.data.synthetic.randomize import RandomizedSource
from gr_jax.eval.depth_metrics import depth_metrics
from gr_jax.models.depth_model import DepthModel
from gr_jax.models.evaluate import predict_frames, sequence_frames
from gr_jax.models.pretrain import load_frames


def scores(model: DepthModel, rgb: np.ndarray, gt: np.ndarray) -> dict:
    pred = predict_frames(model.predict, rgb)
    kw = dict(min_depth=0.1, max_depth=10.0)
    raw = depth_metrics(pred, gt, **kw)
    med = depth_metrics(pred, gt, median_scaling=True, **kw)
    return {"frames": len(rgb), "abs_rel": round(raw["abs_rel"], 4),
            "abs_rel_median": round(med["abs_rel"], 4), "delta1_median": round(med["delta1"], 4)}


def split_frames(split: str, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    parts = [sequence_frames(synthetic.load_sequence(split, n), 5) for n in names]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def randomized_frames(model: DepthModel, rooms: int, first: int) -> tuple:
    net = model.network.config
    src = RandomizedSource(rooms=rooms, views=16, first=first)
    return load_frames(src, "train", src.list_sequences("train"), net.height, net.width, None)


def trained_rooms(model: DepthModel) -> range:
    """The randomised rooms in the model's (last stage's) training data, from its manifest."""
    cfg = model.manifest.get("training", {}).get("pretrain_config", {})
    if cfg.get("train_data") not in ("randomized", "mixed"):
        return range(0)
    first = int(cfg.get("train_first", 0))
    return range(first, first + int(cfg.get("train_sequences", 0)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="gr_jax_base")
    p.add_argument("--rooms", type=int, default=24, help="randomised rooms per set")
    p.add_argument("--unseen", type=int, default=6000,
                   help="first randomised room of the second set (gr_jax_base saw 0-1599)")
    args = p.parse_args()
    model = DepthModel.load(args.model)
    split_rooms = synthetic.list_sequences("train")[::6]
    seen = trained_rooms(model)
    sets = {"train-split rooms": (lambda: split_frames("train", split_rooms), True),
            f"randomised rooms 0-{args.rooms - 1}":
                (lambda: randomized_frames(model, args.rooms, 0), 0 in seen),
            f"randomised rooms {args.unseen}-{args.unseen + args.rooms - 1}":
                (lambda: randomized_frames(model, args.rooms, args.unseen), args.unseen in seen),
            "val": (lambda: split_frames("val", synthetic.list_sequences("val")), False)}
    for label, (frames, trained) in sets.items():
        t0 = time.perf_counter()
        rgb, gt = frames()
        print(json.dumps({"model": args.model, "set": label, "trained_on": trained,
                          **scores(model, rgb, gt),
                          "wall_s": round(time.perf_counter() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
