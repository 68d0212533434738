"""The SLAM inside the refinement loop (pseudo-RGBD, paper Sec. 3.1 and Fig. 1).

Each frame is tracked with the depth the network being refined predicts for it at that moment
(its parameters after the previous frame's refinement steps), and handed to refinement as a
`RefineFrame` at once. The map takes the network's scale, so refinement needs no scale
alignment. `gr-jax run --slam --set slam.mode=prgbd` runs it; `refine_sequence` calls it with
its refiner's inference (see `OnlineSlamFrames.__call__`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from gr_jax.refine.inputs import RefineFrame, network_image
from gr_jax.refine.run import upsample_depth
from gr_jax.slam.commands import SlamRecorder
from gr_jax.slam.outputs import refine_frame


class OnlineSlamFrames:
    """Refinement's frames from a pRGBD SLAM run fed the refined depth; the SLAM's files go
    to out (`finish`, once the loop is done). cfg: the whole `Config` (slam.mode prgbd)."""

    def __init__(self, seq, cfg, out, size_hw: tuple[int, int]):
        if cfg.slam.mode != "prgbd":
            raise ValueError(f"online SLAM needs slam.mode prgbd, got {cfg.slam.mode!r}")
        self.seq, self.size_hw = seq, tuple(size_hw)
        self.max_points = cfg.refine.max_map_points
        self.recorder = SlamRecorder(seq, cfg, out)

    def __call__(self, infer: Callable[[np.ndarray], np.ndarray]) -> Iterator[RefineFrame]:
        """Frames in order; infer: images [B, h, w, 3] -> depth [B, h, w] with the current
        parameters, asked for each frame before that frame is refined."""
        H, W = self.seq.intrinsics.height, self.seq.intrinsics.width
        rng = np.random.default_rng(0)
        for i in range(len(self.seq)):
            f = self.seq[i]
            depth = upsample_depth(np.asarray(infer(network_image(f.rgb, self.size_hw)[None])[0]),
                                   (H, W))
            r = self.recorder.track(i, depth, f)
            yield refine_frame(r, i, f.timestamp, f.rgb, self.seq.intrinsics, self.size_hw,
                               self.max_points, rng)

    def finish(self) -> dict:
        """Write the SLAM's files (poses after its last BA) and return its summary."""
        return self.recorder.finish()

    @property
    def poses(self) -> np.ndarray:
        """[N, 4, 4] the SLAM's final T_wc of the frames tracked so far (NaN: not tracked)."""
        return self.recorder.poses
