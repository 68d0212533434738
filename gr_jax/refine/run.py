"""Run online refinement over a sequence and score it: pretrained vs refined depth."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from gr_jax.config import Config, EvalConfig
from gr_jax.data.sequence import Sequence
from gr_jax.eval.depth_metrics import depth_metrics
from gr_jax.geometry.camera import rescale
from gr_jax.geometry.image import resize
from gr_jax.refine.inputs import RefineFrame, ScaleAlignment, depth_at_points, oracle_frames
from gr_jax.refine.refiner import OnlineRefiner


def upsample_depth(depth: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Depth [h, w] -> [H, W] with the resize `DepthModel.predict` uses."""
    if depth.shape == tuple(size_hw):
        return depth
    out, _ = resize(jnp.asarray(depth)[None, ..., None], (size_hw[1], size_hw[0]))
    return np.asarray(out[0, ..., 0])


MIN_RATIO_POINTS = 5  # fewer map points in a frame: no point ratio (NaN)


def point_ratio(depth: np.ndarray, frame: RefineFrame) -> float:
    """Median over the frame's map points of depth [h, w] (network resolution) at the point's
    pixel over the point's depth: how far the frame's depth is off the map's scale (NaN with
    fewer than MIN_RATIO_POINTS points)."""
    d, d_map = depth_at_points(depth, frame)
    return float(np.median(d / d_map)) if len(d) >= MIN_RATIO_POINTS else float("nan")


def refine_sequence(seq: Sequence, model, cfg: Config,
                    frames: Iterable[RefineFrame] | Callable | None = None,
                    progress: bool = True, scale_align: bool = False) -> dict:
    """Alg. 1 over seq; returns per-frame refined/pretrained depth (full res), the poses used
    (NaN where tracking failed), the refinement steps run before each frame's depth was saved
    ("steps"), its depth's median ratio to its own map points ("point_ratio", NaN without
    points), stats, timing.

    frames: the refinement inputs (default: oracle poses and points from ground truth), or a
    callable frames(infer) -> inputs, infer(images [B, h, w, 3]) -> depth [B, h, w] with the
    parameters of the moment (the online pRGBD SLAM, `gr_jax.slam.online`).
    scale_align: the frames' poses and map points have an arbitrary (monocular) scale; align
    them to the pretrained network first (`ScaleAlignment`); result["scale"] is the factor.
    """
    h, w = model.input_size
    H, W = seq.intrinsics.height, seq.intrinsics.width
    K_net = rescale(seq.intrinsics, (w, h))
    if frames is None:
        frames = oracle_frames(seq, (h, w), cfg.oracle, cfg.refine.max_map_points)
    refiner = OnlineRefiner(model.network, model.params, K_net, cfg.refine, cfg.losses)
    if callable(frames):
        frames = frames(refiner.infer)
    aligner = None
    if scale_align:
        aligner = ScaleAlignment(lambda im: refiner.infer(im, model.params))
        frames = aligner.frames(frames)
    refined, pretrained, index, poses, steps, ratios = [], [], [], [], [], []
    t0 = time.perf_counter()
    for f in tqdm(frames, total=len(seq), desc=f"refine {seq.name}", disable=not progress):
        depth = refiner.process(f)
        ratios.append(point_ratio(np.asarray(depth), f))
        refined.append(upsample_depth(depth, (H, W)))
        pretrained.append(upsample_depth(refiner.infer(f.image[None], model.params)[0], (H, W)))
        index.append(f.index)
        steps.append(refiner.stats["keyframe_steps"] + refiner.stats["frame_steps"])
        poses.append(f.T_wc if f.tracking_ok else np.full((4, 4), np.nan, np.float32))
    if not index:
        raise ValueError(f"{seq.name}: no frames to refine")
    wall = time.perf_counter() - t0
    return {"index": np.array(index), "poses": np.stack(poses), "refined": np.stack(refined),
            "pretrained": np.stack(pretrained), "steps": np.array(steps),
            "point_ratio": np.array(ratios),
            "stats": dict(refiner.stats),
            "history": refiner.history, "wall_s": wall, "params": refiner.params,
            "scale": None if aligner is None else aligner.scale}


def score(seq: Sequence, result: dict, cfg: EvalConfig | None = None) -> dict:
    """Depth metrics of both predictions against the sequence's GT depth, raw and per-frame
    median-scaled, over the frames that have GT depth (all None if none has)."""
    cfg = cfg or EvalConfig()
    gt = [seq[int(i)].depth for i in result["index"]]
    have = np.array([g is not None for g in gt])
    keys = ("pretrained", "refined")
    if not have.any():
        return {k: None for k in (*keys, *(f"{k}_median_scaled" for k in keys))} | {"frames": 0}
    gt = np.stack([g for g in gt if g is not None])
    kw = dict(min_depth=cfg.min_depth, max_depth=cfg.max_depth)
    return {k: depth_metrics(result[k][have], gt, **kw) for k in keys} | {
        f"{k}_median_scaled": depth_metrics(result[k][have], gt, median_scaling=True, **kw)
        for k in keys} | {"frames": int(have.sum())}
