"""How the pretrained network's scale moves along a sequence: per frame, the median of
ground-truth / predicted depth over the pixels with ground truth in the evaluation range.

Monocular runs take their metric scale from this network on a few frames (`ScaleAlignment`,
paper Eq. 1), so a ratio that swings along the sequence makes the chain's raw depth error
depend on which frames those are.

    python experiments/pretrained_scale.py val/mav --frames 150 --every 5
    python experiments/pretrained_scale.py val/mav --set model=gr_jax_small

Prints one JSON object: the sequence, the frame indices, the ratios, and their median / min /
max. Use `val` or `train` sequences for decisions.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def frame_ratios(seq, model, every: int, min_depth: float, max_depth: float
                 ) -> tuple[list[int], list[float]]:
    """(frame indices, median GT / predicted depth) of every `every`-th frame with GT depth."""
    import cv2

    index, ratio = [], []
    for i in range(0, len(seq), every):
        f = seq[i]
        if f.depth is None:
            continue
        d = np.asarray(model.predict(f.rgb[None]))[0]
        d = cv2.resize(d, (f.depth.shape[1], f.depth.shape[0]), interpolation=cv2.INTER_LINEAR)
        ok = (f.depth > min_depth) & (f.depth < max_depth) & (d > 0)
        if ok.any():
            index.append(i)
            ratio.append(float(np.median(f.depth[ok] / d[ok])))
    return index, ratio


def main() -> None:
    from gr_jax.config import load_config
    from gr_jax.data.open import synthetic_name
    from gr_jax.data.synthetic import load_sequence
    from gr_jax.models.depth_model import DepthModel

    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sequence", help="SPLIT/NAME of the synthetic benchmark")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    try:
        split, name = synthetic_name(args.sequence, prefix="")
    except ValueError as e:
        ap.error(str(e))
    cfg = load_config(None, args.set)
    seq = load_sequence(split, name, num_frames=args.frames, progress=False)
    model = DepthModel.load(cfg.model)
    index, ratio = frame_ratios(seq, model, args.every, cfg.eval.min_depth, cfg.eval.max_depth)
    r = np.array(ratio)
    print(json.dumps({"sequence": args.sequence, "model": cfg.model, "frames": index,
                      "gt_over_pred": [round(x, 3) for x in ratio],
                      "median": round(float(np.median(r)), 3) if r.size else None,
                      "min": round(float(r.min()), 3) if r.size else None,
                      "max": round(float(r.max()), 3) if r.size else None}))


if __name__ == "__main__":
    main()
