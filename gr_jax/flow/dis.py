"""OpenCV's Dense Inverse Search flow (Kroeger et al. 2016): fast on a CPU, the default."""

from __future__ import annotations

import cv2
import numpy as np

PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
           "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
           "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}


class DISFlow:
    """`flow(prev, cur)` by cv2.DISOpticalFlow; prev, cur: [H, W] uint8 -> [H, W, 2] float32."""

    def __init__(self, preset: str = "medium"):
        if preset not in PRESETS:
            raise ValueError(f"DIS preset: expected one of {sorted(PRESETS)}, got {preset!r}")
        self.preset = preset
        self._dis = cv2.DISOpticalFlow_create(PRESETS[preset])

    def flow(self, prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
        for name, im in (("prev", prev), ("cur", cur)):
            if im.dtype != np.uint8 or im.ndim != 2:
                raise ValueError(f"{name}: expected [H, W] uint8, got {im.dtype} {im.shape}")
        if prev.shape != cur.shape:
            raise ValueError(f"prev {prev.shape} and cur {cur.shape} differ in size")
        return self._dis.calc(prev, cur, None)


def make_flow(name: str = "dis", preset: str = "medium") -> DISFlow:
    """A flow estimator by name (`dis`; others plug in through the FlowEstimator protocol)."""
    if name != "dis":
        raise ValueError(f"flow estimator: expected 'dis', got {name!r}")
    return DISFlow(preset)
