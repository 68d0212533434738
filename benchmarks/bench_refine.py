"""One keyframe refinement (K* steps on a 5-frame snippet) and one per-frame refinement (K
steps), after compile.
Each line carries the model's name and the load average it ran under."""

from __future__ import annotations

import os
import time

import jax
import numpy as np
from _common import emit, parser

from gr_jax.config import RefineConfig
from gr_jax.losses.registry import LossConfig
from gr_jax.models.depth_model import DepthModel
from gr_jax.refine.inputs import RefineFrame, pad_points
from gr_jax.refine.step import init_state, make_batch, make_optimizer, make_train_step


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--model", default=None, help="shipped model name or checkpoint path "
                   "(default: the default model, random weights when none is shipped)")
    args = p.parse_args()
    if args.model:
        model = DepthModel.load(args.model)
    else:
        try:
            model = DepthModel.load()
        except FileNotFoundError:
            model = DepthModel.create()
    name = model.manifest.get("name", args.model or "random")
    cfg = RefineConfig()
    h, w = model.input_size
    rng = np.random.default_rng(0)
    K = np.array([[w * 0.9, 0, (w - 1) / 2], [0, w * 0.9, (h - 1) / 2], [0, 0, 1]], np.float32)
    frames = []
    for i in range(5):
        T = np.eye(4, dtype=np.float32)
        T[0, 3] = 0.05 * i
        uv = rng.uniform(0, [w - 1, h - 1], (200, 2))
        frames.append(RefineFrame(i, i / 30, rng.random((h, w, 3), np.float32), T,
                                  *pad_points(uv, rng.uniform(1, 4, 200), cfg.max_map_points)))
    opt = make_optimizer(cfg.lr, model.params, cfg.freeze, model.param_groups())
    step = make_train_step(model.apply, opt, LossConfig())
    state = init_state(model.params, opt)
    batch = make_batch(frames[3], [frames[0], frames[1], frames[2], frames[4]], 4, K)
    t0 = time.perf_counter()
    state, m = step(state, batch)
    jax.block_until_ready(m["loss"])
    emit("refine", f"{h}x{w}", "compile_s", round(time.perf_counter() - t0, 3), "s")
    repeats = 3 if args.quick else 10
    t0 = time.perf_counter()
    for _ in range(repeats):
        for _ in range(cfg.keyframe_steps):
            state, m = step(state, batch)
        jax.block_until_ready(m["loss"])
    emit("refine", f"{h}x{w}", "keyframe_refine_s", round((time.perf_counter() - t0) / repeats, 4),
         "s", steps=cfg.keyframe_steps, model=name, loadavg=os.getloadavg())
    t0 = time.perf_counter()
    for _ in range(repeats):
        for _ in range(cfg.frame_steps):
            state, m = step(state, batch)
        jax.block_until_ready(m["loss"])
    emit("refine", f"{h}x{w}", "perframe_refine_s", round((time.perf_counter() - t0) / repeats, 4),
         "s", steps=cfg.frame_steps, model=name, loadavg=os.getloadavg())


if __name__ == "__main__":
    main()
