"""Surface textures: scikit-image photographs and procedural noise, prefiltered into mip chains.

Each split draws photographs from its own group, so test rooms show images the depth network
never saw in `train`. Textures are addressed with mirror repetition, so tiling has no seams.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
import skimage.data

# Disjoint photograph groups (all shipped inside scikit-image, no download).
PHOTO_GROUPS: dict[str, tuple[str, ...]] = {
    "train": ("grass", "chelsea", "camera", "coins", "immunohistochemistry", "cell", "retina",
              "clock"),
    "val": ("moon", "colorwheel", "horse"),
    "test": ("brick", "gravel", "coffee", "astronaut", "rocket", "hubble_deep_field", "page",
             "text", "logo"),
}
TEXTURE_SIZE = 256


@functools.lru_cache(maxsize=32)
def load_photo(name: str) -> np.ndarray:
    """A scikit-image photograph as float32 [h, w, 3] in [0, 1]."""
    img = np.asarray(getattr(skimage.data, name)())
    if img.dtype == bool:
        img = img.astype(np.float32)
    else:
        img = img.astype(np.float32) / 255.0
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=-1)
    return np.ascontiguousarray(img[..., :3])


def fractal_noise(rng: np.random.Generator, size: int, beta: float = 2.0,
                  min_period: float = 4.0) -> np.ndarray:
    """Periodic 1/f^beta noise [size, size], zero mean, unit std."""
    fx = np.fft.fftfreq(size)[None, :]
    fy = np.fft.fftfreq(size)[:, None]
    f = np.sqrt(fx**2 + fy**2)
    amp = np.where(f > 0, np.maximum(f, 1.0 / size) ** (-beta / 2), 0.0)
    amp = amp * (f <= 1.0 / min_period)
    spec = amp * np.fft.fft2(rng.standard_normal((size, size)))
    n = np.real(np.fft.ifft2(spec))
    return ((n - n.mean()) / (n.std() + 1e-12)).astype(np.float32)


def _crop_resize(img: np.ndarray, rng: np.random.Generator, size: int) -> np.ndarray:
    h, w = img.shape[:2]
    side = int(min(h, w) * rng.uniform(0.45, 1.0))
    y = int(rng.integers(0, h - side + 1))
    x = int(rng.integers(0, w - side + 1))
    crop = img[y:y + side, x:x + side]
    return cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA)


def photo_texture(rng: np.random.Generator, group: str, size: int = TEXTURE_SIZE,
                  name: str | None = None) -> np.ndarray:
    """A photograph from `group`, cropped, tinted, contrast-jittered and noise-modulated."""
    names = PHOTO_GROUPS[group]
    img = _crop_resize(load_photo(name or names[int(rng.integers(len(names)))]), rng, size)
    mean = img.mean(axis=(0, 1), keepdims=True)
    img = mean + rng.uniform(0.6, 1.2) * (img - mean)
    tint = rng.uniform(0.7, 1.0, size=3)
    img = img * tint * (1.0 + 0.15 * fractal_noise(rng, size, beta=2.5)[..., None])
    return np.clip(img, 0.02, 1.0).astype(np.float32)


def noise_texture(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Procedural two-colour fractal noise (stone, plaster, carpet-like)."""
    c0, c1 = rng.uniform(0.1, 0.9, size=(2, 3))
    n = fractal_noise(rng, size, beta=rng.uniform(1.2, 3.0), min_period=rng.uniform(2.0, 6.0))
    w = 1.0 / (1.0 + np.exp(-1.5 * n))[..., None]
    return np.clip(c0 * (1 - w) + c1 * w, 0.02, 1.0).astype(np.float32)


def plain_texture(rng: np.random.Generator, size: int = TEXTURE_SIZE,
                  amplitude: float = 0.015) -> np.ndarray:
    """A deliberately low-texture surface: one paint colour with faint smooth noise."""
    colour = rng.uniform(0.55, 0.9, size=3)
    n = fractal_noise(rng, size, beta=3.0)
    return np.clip(colour * (1.0 + amplitude * n[..., None]), 0.02, 1.0).astype(np.float32)


def mip_chain(tex: np.ndarray) -> list[np.ndarray]:
    """Box-filtered pyramid [S, S, 3], [S/2, S/2, 3], ..., [1, 1, 3] (S a power of two)."""
    size = tex.shape[0]
    if tex.shape[:2] != (size, size) or size & (size - 1):
        raise ValueError(f"texture: expected a square power-of-two image, got {tex.shape}")
    levels = [tex.astype(np.float32)]
    while levels[-1].shape[0] > 1:
        t = levels[-1]
        levels.append(0.25 * (t[0::2, 0::2] + t[1::2, 0::2] + t[0::2, 1::2] + t[1::2, 1::2]))
    return levels


def pack_textures(textures: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mip chains of M textures -> (texels [T, 3] float32, offsets [M, L] int32)."""
    chains = [mip_chain(t) for t in textures]
    sizes = {c[0].shape[0] for c in chains}
    if len(sizes) != 1:
        raise ValueError(f"textures: all must share one size, got {sorted(sizes)}")
    flat, offsets, pos = [], [], 0
    for chain in chains:
        row = []
        for level in chain:
            row.append(pos)
            flat.append(level.reshape(-1, 3))
            pos += level.shape[0] * level.shape[1]
        offsets.append(row)
    return np.concatenate(flat, 0), np.asarray(offsets, np.int32)
