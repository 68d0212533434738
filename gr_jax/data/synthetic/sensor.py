"""Camera sensor effects on rendered irradiance: vignetting, shot + read noise, 8-bit output.

Motion blur is the average of renders over the exposure (see `exposure_times`); the sensor
model runs on the blurred image, as in a real camera.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class SensorModel:
    """Per-sequence constants: vignetting strength, gain, noise (std of [0, 1] intensities)."""

    vignetting: float = 0.25  # relative fall-off at the image corner
    gain: float = 1.0
    read_noise: float = 0.004
    shot_noise: float = 0.0006  # variance per unit intensity
    exposure: float = 0.0  # seconds; > 0 with blur_samples > 1 gives motion blur
    blur_samples: int = 1

    @classmethod
    def random(cls, rng: np.random.Generator, exposure: float = 0.0,
               blur_samples: int = 1) -> SensorModel:
        return cls(vignetting=float(rng.uniform(0.15, 0.35)), gain=float(rng.uniform(0.9, 1.1)),
                   read_noise=float(rng.uniform(0.002, 0.006)),
                   shot_noise=float(rng.uniform(0.0003, 0.001)), exposure=exposure,
                   blur_samples=blur_samples)


def vignette(height: int, width: int, strength: float) -> jax.Array:
    """[H, W] gain 1 at the centre falling smoothly (cos^4-like) to 1 - strength at corners."""
    v, u = jnp.meshgrid(jnp.linspace(-1, 1, height), jnp.linspace(-1, 1, width), indexing="ij")
    r2 = (u * u + v * v) / 2.0
    return 1.0 - strength * r2 * (2.0 - r2)


@jax.jit
def apply_sensor(rgb: jax.Array, key: jax.Array, vignetting, gain, read_noise,
                 shot_noise) -> jax.Array:
    """rgb [.., H, W, 3] irradiance -> noisy 8-bit sensor image (uint8, rounded)."""
    H, W = rgb.shape[-3:-1]
    x = rgb * gain * vignette(H, W, vignetting)[..., None]
    sigma = jnp.sqrt(read_noise**2 + shot_noise * jnp.clip(x, 0.0, 1.0))
    x = jnp.clip(x + sigma * jax.random.normal(key, x.shape, x.dtype), 0.0, 1.0)
    return jnp.round(x * 255.0).astype(jnp.uint8)


def exposure_times(t: np.ndarray, sensor: SensorModel) -> np.ndarray:
    """[N, S] sub-exposure times centred on frame times t [N] (S = blur_samples)."""
    s = sensor.blur_samples
    if s <= 1 or sensor.exposure <= 0:
        return np.asarray(t, np.float64)[:, None]
    offsets = (np.arange(s) + 0.5) / s - 0.5
    return np.asarray(t, np.float64)[:, None] + sensor.exposure * offsets[None]

