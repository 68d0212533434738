"""Training augmentation: per-image photometric jitter, grey images and horizontal flips (pure,
jit-able)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from gr_jax.geometry.image import rgb_to_gray


@dataclasses.dataclass(frozen=True)
class AugmentConfig:
    """Each factor is drawn uniformly in [1 - x, 1 + x] per image; noise std in [0, noise];
    grayscale: the probability that an image becomes its grey level in all three channels, as
    a monochrome camera (EuRoC's) delivers it (0: never, and the random draws of the other
    terms are those of a config without it)."""

    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    gamma: float = 0.2
    noise: float = 0.02
    flip_prob: float = 0.5
    grayscale: float = 0.0

    def __post_init__(self) -> None:
        for name in ("flip_prob", "grayscale"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"augment.{name}: a probability in [0, 1], got "
                                 f"{getattr(self, name)}")


def _factor(key: jax.Array, batch: int, spread: float) -> jax.Array:
    return jax.random.uniform(key, (batch, 1, 1, 1), minval=1.0 - spread, maxval=1.0 + spread)


def photometric(key: jax.Array, images: jax.Array, cfg: AugmentConfig) -> jax.Array:
    """Brightness, contrast, saturation, gamma and Gaussian noise; images [B, H, W, 3] in [0, 1]."""
    B = images.shape[0]
    kb, kc, ks, kg, kn, kn2 = jax.random.split(key, 6)
    x = images * _factor(kb, B, cfg.brightness)
    mean = jnp.mean(x, axis=(1, 2, 3), keepdims=True)
    x = mean + (x - mean) * _factor(kc, B, cfg.contrast)
    gray = rgb_to_gray(x)[..., None]
    x = gray + (x - gray) * _factor(ks, B, cfg.saturation)
    x = jnp.clip(x, 0.0, 1.0) ** _factor(kg, B, cfg.gamma)
    std = jax.random.uniform(kn2, (B, 1, 1, 1), maxval=cfg.noise)
    x = x + std * jax.random.normal(kn, x.shape)
    return jnp.clip(x, 0.0, 1.0)


def random_flip(key: jax.Array, images: jax.Array, depth: jax.Array, prob: float):
    """Flip each (image [B, H, W, 3], depth [B, H, W]) pair left-right with probability prob."""
    flip = jax.random.bernoulli(key, prob, (images.shape[0],))
    images = jnp.where(flip[:, None, None, None], images[:, :, ::-1], images)
    depth = jnp.where(flip[:, None, None], depth[:, :, ::-1], depth)
    return images, depth


def augment(key: jax.Array, images: jax.Array, depth: jax.Array, cfg: AugmentConfig):
    """Photometric jitter + flips: (images [B, H, W, 3], depth [B, H, W]) -> the same shapes."""
    kp, kf = jax.random.split(key)
    images, depth = random_flip(kf, images, depth, cfg.flip_prob)
    if cfg.grayscale > 0:
        kp, kg = jax.random.split(kp)
        return random_gray(kg, photometric(kp, images, cfg), cfg.grayscale), depth
    return photometric(kp, images, cfg), depth


def random_gray(key: jax.Array, images: jax.Array, prob: float) -> jax.Array:
    """Each image [B, H, W, 3] replaced by its grey level (in every channel) with probability
    prob."""
    gray = jax.random.bernoulli(key, prob, (images.shape[0],))
    return jnp.where(gray[:, None, None, None], rgb_to_gray(images)[..., None], images)
