"""Seeded perturbations of frames: +-1 grey-level noise (the same run once more as chance
would have it) and a different camera (`OtherCamera`).

A monocular SLAM run is chaotic: it moves in the last bit between CPUs, and then by tens of
percent. Running a sequence again with its frames dithered by a seeded +-1 grey level is
another sample of that chance, so a change (or a comparison of two systems) can be weighed
against the spread of a few seeds (`experiments/slam_diagnose.py --dither`,
`benchmarks/bench_slam.py --dither`).
"""

from __future__ import annotations

import numpy as np

from gr_jax.slam.frontend import to_uint8


def dithered(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """uint8 image (gray, or RGB as uint8 or float in [0, 1]) with -1 / 0 / +1 grey level
    added per pixel (clipped; in RGB, the same step in every channel, so its grey value moves
    by the same +-1 where no channel clips)."""
    image = to_uint8(image)  # as the SLAM would round it
    step = rng.integers(-1, 2, image.shape[:2], dtype=np.int16)
    if image.ndim == 3:
        step = step[..., None]
    return np.clip(image.astype(np.int16) + step, 0, 255).astype(np.uint8)


class OtherCamera:
    """Frames as a different camera would give them: a seeded response curve (gamma in
    [1/gamma_max, gamma_max]), vignetting (a radial fall-off to 1 - vignette at the corners,
    vignette drawn in [0.5, 1] x `vignette`), an auto-exposure gain that wanders frame to frame
    (log gain a random walk of `gain_step` a frame, held within +-`gain_max`) and Gaussian
    read noise of `noise` grey levels in each channel (about 0.67 x that in the grey image of
    an RGB frame); one instance per sequence, called on its frames in order. One generator
    draws the gain steps and the noise, so a seed's gain path depends on the frame size.
    The synthetic renders are one ideal camera; real ones (TUM's Kinect, EuRoC's
    global-shutter grey camera) are none of these things, and the flow's brightness
    constancy, ORB's thresholds and the depth network's input all meet it
    (`experiments/slam_diagnose.py --camera SEED`, `benchmarks/bench_slam.py --camera SEED`).
    """

    def __init__(self, seed: int, gamma_max: float = 1.3, vignette: float = 0.4,
                 gain_step: float = 0.02, gain_max: float = 0.3, noise: float = 2.0):
        if not (gamma_max >= 1 and 0 <= vignette < 1 and gain_step >= 0 and gain_max >= 0
                and noise >= 0):
            raise ValueError(f"OtherCamera: gamma_max >= 1, vignette in [0, 1), gain_step, "
                             f"gain_max, noise >= 0 expected, got {gamma_max}, {vignette}, "
                             f"{gain_step}, {gain_max}, {noise}")
        self.rng = np.random.default_rng(seed)
        self.gamma = float(gamma_max ** self.rng.uniform(-1, 1))
        self.vignette = float(vignette * self.rng.uniform(0.5, 1.0))
        self.gain_step, self.gain_max, self.noise = gain_step, gain_max, noise
        self.log_gain = 0.0
        self._falloff: np.ndarray | None = None

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """The next frame (gray, or RGB as uint8 or float in [0, 1]) -> uint8 of its shape."""
        x = to_uint8(image).astype(np.float32) / 255.0
        H, W = x.shape[:2]
        if self._falloff is None or self._falloff.shape != (H, W):
            v, u = np.mgrid[0:H, 0:W].astype(np.float32)
            r2 = ((u - (W - 1) / 2) ** 2 + (v - (H - 1) / 2) ** 2) / (((W - 1) / 2) ** 2
                                                                     + ((H - 1) / 2) ** 2)
            self._falloff = 1.0 - self.vignette * r2
        self.log_gain = float(np.clip(self.log_gain + self.rng.normal(0, self.gain_step),
                                      -self.gain_max, self.gain_max))
        scale = self._falloff * np.exp(self.log_gain)
        y = x ** self.gamma * (scale[..., None] if x.ndim == 3 else scale) * 255.0
        y = y + self.rng.normal(0, self.noise, y.shape).astype(np.float32)
        return np.clip(np.rint(y), 0, 255).astype(np.uint8)
