"""The online refinement loop of Alg. 1, as a small synchronous driver around `train_step`."""

from __future__ import annotations

import collections

import numpy as np

from gr_jax.config import RefineConfig
from gr_jax.geometry.camera import Intrinsics
from gr_jax.losses.registry import LossConfig
from gr_jax.models.compile import conv_jit
from gr_jax.refine.inputs import RefineFrame
from gr_jax.refine.queues import Snippet, SnippetQueues
from gr_jax.refine.step import init_state, make_batch, make_optimizer, make_train_step


class OnlineRefiner:
    """Keyframe refinement (K* steps on {i-9, i-6, i-3, i+1}) and per-frame refinement (K steps
    on 3 keyframes + 2 frames), gated by camera translation; `process` returns the refined
    depth of each incoming frame at network resolution.

    network: a `DepthNetwork` (apply, param_groups); K_net: intrinsics at network resolution.
    """

    def __init__(self, network, params, K_net: Intrinsics, cfg: RefineConfig | None = None,
                 loss_cfg: LossConfig | None = None):
        cfg = cfg or RefineConfig()
        loss_cfg = loss_cfg or LossConfig()
        self.network = network
        self.cfg = cfg
        self.K = np.asarray(K_net.K, np.float32)
        labels = network.param_groups(params)
        self.optimizer = make_optimizer(cfg.lr, params, tuple(cfg.freeze), labels)
        self.state = init_state(params, self.optimizer)
        self.train_step = make_train_step(network.apply, self.optimizer, loss_cfg)
        self._infer = conv_jit(network.apply)
        self.queues = SnippetQueues(cfg.keyframe_queue_len, cfg.frame_queue_len,
                                    cfg.keyframe_translation, cfg.frame_translation)
        self.n_sources = max(len(cfg.keyframe_offsets), cfg.frame_keyframes + 1)
        self.paused = False
        self.stats = collections.Counter()
        self.history: list[dict[str, float]] = []

    @property
    def params(self):
        return self.state.params

    def on_slam_failure(self) -> None:
        """Clear both queues and pause keyframe refinement until Q* refills."""
        self.queues.clear()
        self.paused = True
        self.stats["failures"] += 1

    def _steps(self, snippet: Snippet | None, n_steps: int, kind: str) -> None:
        if snippet is None or len(snippet.sources) < self.cfg.min_sources:
            return
        batch = make_batch(snippet.target, snippet.sources, self.n_sources, self.K)
        for _ in range(n_steps):
            self.state, metrics = self.train_step(self.state, batch)
            self.stats[f"{kind}_steps"] += 1
            self.history.append({"kind": kind, "frame": snippet.target.index,
                                 **{k: float(v) for k, v in metrics.items()}})

    def process(self, frame: RefineFrame) -> np.ndarray:
        """Feed one frame (Alg. 1 loop body); returns its refined depth [h, w]."""
        if not frame.tracking_ok:
            self.on_slam_failure()
            return self.infer(frame.image[None])[0]
        if self.queues.offer_keyframe(frame):
            self.stats["keyframes"] += 1
            if self.paused and len(self.queues.keyframes) >= 2:
                self.paused = False
            if not self.paused:
                self._steps(self.queues.keyframe_snippet(self.cfg.keyframe_offsets),
                            self.cfg.keyframe_steps, "keyframe")
        if self.cfg.per_frame and self.queues.offer_frame(frame) and not self.paused:
            snippet = self.queues.frame_snippet(self.cfg.frame_keyframes)
            if snippet is not None and snippet.target is frame:
                self._steps(snippet, self.cfg.frame_steps, "frame")
        return self.infer(frame.image[None])[0]

    def infer(self, images: np.ndarray, params=None) -> np.ndarray:
        """Depth [B, h, w] of images [B, h, w, 3] at network resolution (current params)."""
        return np.asarray(self._infer(self.state.params if params is None else params, images))
