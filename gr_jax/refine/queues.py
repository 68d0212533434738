"""Keyframe selection by camera translation and the two data queues of Alg. 1.

A frame becomes a keyframe only when the camera has *translated* enough since the last
keyframe, so a static camera or a pure rotation never adds a refinement step (paper Sec. 3.2).
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Any

import numpy as np


def translation_between(T_a: np.ndarray, T_b: np.ndarray) -> float:
    """Distance between the camera centres of two poses T_wc (metres)."""
    return float(np.linalg.norm(np.asarray(T_a)[:3, 3] - np.asarray(T_b)[:3, 3]))


@dataclasses.dataclass
class Snippet:
    """A target frame and its source frames A_i (oldest first)."""

    target: Any
    sources: list[Any]


class SnippetQueues:
    """The keyframe queue Q* (len 11) and the per-frame queue Q (len 2) with their gates."""

    def __init__(self, keyframe_len: int = 11, frame_len: int = 2,
                 keyframe_translation: float = 0.05, frame_translation: float = 0.01):
        self.keyframes: collections.deque = collections.deque(maxlen=keyframe_len)
        self.frames: collections.deque = collections.deque(maxlen=frame_len)
        self.keyframe_translation = keyframe_translation
        self.frame_translation = frame_translation

    def clear(self) -> None:
        """SLAM failure: the poses in the queues no longer share a map."""
        self.keyframes.clear()
        self.frames.clear()

    @staticmethod
    def _offer(queue: collections.deque, item, min_translation: float) -> bool:
        if queue and translation_between(queue[-1].T_wc, item.T_wc) < min_translation:
            return False
        queue.append(item)
        return True

    def offer_keyframe(self, item) -> bool:
        """Append item (with .T_wc) to Q* if it moved far enough from the last keyframe."""
        return self._offer(self.keyframes, item, self.keyframe_translation)

    def offer_frame(self, item) -> bool:
        """Append item to Q if it moved far enough from the last frame in Q."""
        return self._offer(self.frames, item, self.frame_translation)

    def keyframe_snippet(self, offsets: tuple[int, ...] = (-9, -6, -3, 1)) -> Snippet | None:
        """Target i = the second newest keyframe; sources i+o for the offsets that exist."""
        n = len(self.keyframes)
        pos_after = max((o for o in offsets if o > 0), default=0)
        i = n - 1 - pos_after
        if i < 0:
            return None
        sources = [self.keyframes[i + o] for o in offsets if 0 <= i + o < n]
        return Snippet(self.keyframes[i], sources) if sources else None

    def frame_snippet(self, n_keyframes: int = 3) -> Snippet | None:
        """Target = newest frame; sources = previous frame + the most recent keyframes."""
        if len(self.frames) < 2:
            return None
        target, previous = self.frames[-1], self.frames[-2]
        recent = [k for k in list(self.keyframes)[-n_keyframes - 1:] if k.index != target.index
                  and k.index != previous.index][-n_keyframes:]
        return Snippet(target, recent + [previous])
