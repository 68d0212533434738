"""Run online refinement over a sequence and score it: pretrained vs refined depth."""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from pathlib import Path

import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from gr_jax.config import Config, to_dict
from gr_jax.data.sequence import Sequence
from gr_jax.eval.depth_metrics import depth_metrics
from gr_jax.geometry.camera import rescale
from gr_jax.geometry.image import resize
from gr_jax.refine.inputs import RefineFrame, oracle_frames
from gr_jax.refine.refiner import OnlineRefiner


def upsample_depth(depth: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Depth [h, w] -> [H, W] with the resize `DepthModel.predict` uses."""
    if depth.shape == tuple(size_hw):
        return depth
    out, _ = resize(jnp.asarray(depth)[None, ..., None], (size_hw[1], size_hw[0]))
    return np.asarray(out[0, ..., 0])


def refine_sequence(seq: Sequence, model, cfg: Config, frames: Iterable[RefineFrame] | None = None,
                    progress: bool = True) -> dict:
    """Alg. 1 over seq; returns per-frame refined/pretrained depth (full res), the poses used
    (NaN where tracking failed), stats, timing.

    frames: the refinement inputs (default: oracle poses and points from ground truth).
    """
    h, w = model.input_size
    H, W = seq.intrinsics.height, seq.intrinsics.width
    K_net = rescale(seq.intrinsics, (w, h))
    if frames is None:
        frames = oracle_frames(seq, (h, w), cfg.oracle, cfg.refine.max_map_points)
    refiner = OnlineRefiner(model.network, model.params, K_net, cfg.refine, cfg.losses)
    refined, pretrained, index, poses = [], [], [], []
    t0 = time.perf_counter()
    for f in tqdm(frames, total=len(seq), desc=f"refine {seq.name}", disable=not progress):
        refined.append(upsample_depth(refiner.process(f), (H, W)))
        pretrained.append(upsample_depth(refiner.infer(f.image[None], model.params)[0], (H, W)))
        index.append(f.index)
        poses.append(f.T_wc if f.tracking_ok else np.full((4, 4), np.nan, np.float32))
    wall = time.perf_counter() - t0
    return {"index": np.array(index), "poses": np.stack(poses), "refined": np.stack(refined),
            "pretrained": np.stack(pretrained), "stats": dict(refiner.stats),
            "history": refiner.history, "wall_s": wall, "params": refiner.params}


def score(seq: Sequence, result: dict, min_depth: float = 0.1, max_depth: float = 10.0) -> dict:
    """Depth metrics of both predictions against the sequence's GT depth (None if absent)."""
    gt = [seq[int(i)].depth for i in result["index"]]
    if any(g is None for g in gt):
        return {"pretrained": None, "refined": None}
    gt = np.stack(gt)
    kw = dict(min_depth=min_depth, max_depth=max_depth)
    return {k: depth_metrics(result[k], gt, **kw) for k in ("pretrained", "refined")} | {
        f"{k}_median_scaled": depth_metrics(result[k], gt, median_scaling=True, **kw)
        for k in ("pretrained", "refined")}


def write_depth_pngs(out: Path, seq: Sequence, result: dict) -> None:
    """depth/<timestamp>.png: refined depth per frame, 16-bit PNG, metres x 5000 (TUM)."""
    from gr_jax.data.files import write_depth

    (Path(out) / "depth").mkdir(parents=True, exist_ok=True)
    for i, d in zip(result["index"], result["refined"], strict=True):
        write_depth(Path(out) / "depth" / f"{seq.timestamps[int(i)]:.6f}.png", d, 5000.0)


def write_outputs(out: Path, seq: Sequence, result: dict, metrics: dict, cfg: Config) -> None:
    """Depth PNGs and metrics.json (written last, so a complete file means a complete run)."""
    out = Path(out)
    write_depth_pngs(out, seq, result)
    summary = {"sequence": seq.name, "frames": int(len(result["index"])),
               "depth": metrics, "refine_stats": result["stats"],
               "runtime": {"wall_s": result["wall_s"],
                           "fps": len(result["index"]) / max(result["wall_s"], 1e-9)},
               "config": to_dict(cfg)}
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
