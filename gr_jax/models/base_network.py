"""`gr_jax_base`'s network: ResNet-style encoder to 1/32, U-Net decoder with skips to 1/4, and an
image-guided convex upsampling (as RAFT upsamples flow) from 1/4 to full resolution.

The head predicts bounded log-depth: u = sigmoid(logit) in (0, 1) maps linearly to
log(depth) in [log min_depth, log max_depth]. Convex upsampling takes, for each full-resolution
pixel, a softmax-weighted combination of the 3x3 low-resolution neighbours' u, with weights
computed from the decoder features and the full-resolution image (space-to-depth at 1/4), so a
depth edge can land on the image edge inside a 4x4 cell instead of being blurred over it.

Every conv is padded explicitly (1 pixel for 3x3) and GroupNorm uses eps 1e-5, so the same
architecture in PyTorch (`gr_jax.models.torch_import`) computes the same function.
Parameters live under `encoder` / `decoder` (see `gr_jax.models.groups`).
"""

from __future__ import annotations

import dataclasses
import math

import flax.linen as nn
import jax
import jax.numpy as jnp

from gr_jax.models.network import IMAGE_MEAN, IMAGE_STD, config_from_dict

ARCH = "resnet_convex"
UPSAMPLE = 4  # decoder output stride; convex upsampling covers it
GN_EPS = 1e-5  # PyTorch's GroupNorm default, so converted weights compute the same function


@dataclasses.dataclass(frozen=True)
class BaseNetConfig:
    """Architecture and output range of the base network; (height, width) is its input size."""

    arch: str = ARCH
    height: int = 192
    width: int = 256
    stem_width: int = 16  # 3x3 stride-2 conv to 1/2
    # ResNet stages at 1/4, 1/8, 1/16, 1/32 (the first block of each downsamples).
    stage_widths: tuple[int, ...] = (32, 64, 96, 128)
    stage_blocks: tuple[int, ...] = (1, 2, 2, 1)
    # Decoder widths at 1/4, 1/8, 1/16, 1/32.
    decoder_widths: tuple[int, ...] = (24, 48, 64, 96)
    guide_width: int = 32  # hidden width of the convex-upsampling mask branch
    norm_groups: int = 8
    min_depth: float = 0.1
    max_depth: float = 20.0
    init_depth: float = 2.5  # the untrained network predicts about this depth everywhere

    def __post_init__(self):
        if self.arch != ARCH:
            raise ValueError(f"arch: expected {ARCH!r}, got {self.arch!r}")
        n = len(self.stage_widths)
        if len(self.stage_blocks) != n or len(self.decoder_widths) != n:
            raise ValueError("stage_widths, stage_blocks and decoder_widths need equal lengths")
        if min(self.stage_blocks) < 1:
            raise ValueError(f"stage_blocks: need >= 1 each, got {self.stage_blocks}")
        step = 2 ** (n + 1)
        if self.height % step or self.width % step:
            raise ValueError(f"height/width ({self.height}, {self.width}) must be multiples "
                             f"of {step} for {n} stages")
        if not 0 < self.min_depth < self.init_depth < self.max_depth:
            raise ValueError("need 0 < min_depth < init_depth < max_depth")

    @classmethod
    def from_dict(cls, d: dict) -> BaseNetConfig:
        """Inverse of `dataclasses.asdict` (lists from JSON become tuples)."""
        return config_from_dict(cls, d)


def u_to_depth(u: jax.Array, min_depth: float, max_depth: float) -> jax.Array:
    """u in [0, 1] -> depth = exp(log min + u (log max - log min)), in [min_depth, max_depth]."""
    lo, hi = math.log(min_depth), math.log(max_depth)
    return jnp.exp(lo + (hi - lo) * u)


def depth_to_logit(depth: float, min_depth: float, max_depth: float) -> float:
    """The pre-sigmoid value whose `u_to_depth` is depth."""
    lo, hi = math.log(min_depth), math.log(max_depth)
    u = (math.log(depth) - lo) / (hi - lo)
    return math.log(u / (1.0 - u))


def space_to_depth(x: jax.Array, f: int) -> jax.Array:
    """[B, H, W, C] -> [B, H/f, W/f, f*f*C], channels ordered (dy, dx, c)."""
    B, H, W, C = x.shape
    x = x.reshape(B, H // f, f, W // f, f, C)
    return x.transpose(0, 1, 3, 2, 4, 5).reshape(B, H // f, W // f, f * f * C)


def neighbours3x3(x: jax.Array) -> jax.Array:
    """[B, h, w, C] -> [B, h, w, 9, C]: the 3x3 neighbourhood (row-major), edge-replicated."""
    h, w = x.shape[1:3]
    p = jnp.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)), mode="edge")
    return jnp.stack([p[:, i:i + h, j:j + w] for i in range(3) for j in range(3)], axis=3)


def convex_upsample(x: jax.Array, mask: jax.Array, f: int) -> jax.Array:
    """RAFT's convex upsampling: x [B, h, w, C], mask logits [B, h, w, 9*f*f] (order (k, dy, dx))
    -> [B, h*f, w*f, C], each output a convex combination of its cell's 3x3 neighbours."""
    B, h, w, C = x.shape
    weights = jax.nn.softmax(mask.reshape(B, h, w, 9, f, f), axis=3)
    up = jnp.einsum("bhwkyx,bhwkc->bhywxc", weights, neighbours3x3(x))
    return up.reshape(B, h * f, w * f, C)


def _conv(features: int, k: int = 3, stride: int = 1, bias: bool = True, name=None):
    p = k // 2
    return nn.Conv(features, (k, k), strides=stride, padding=((p, p), (p, p)), use_bias=bias,
                   name=name)


def upsample2x(x: jax.Array) -> jax.Array:
    """Nearest-neighbour x2 upsampling, [B, H, W, C] -> [B, 2H, 2W, C]."""
    return jnp.repeat(jnp.repeat(x, 2, axis=1), 2, axis=2)


class Block(nn.Module):
    """ResNet basic block (conv-GN-ReLU, conv-GN, + shortcut, ReLU); 1x1 strided projection."""

    features: int
    stride: int
    groups: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        g = min(self.groups, self.features)
        y = _conv(self.features, stride=self.stride, bias=False)(x)
        y = nn.relu(nn.GroupNorm(num_groups=g, epsilon=GN_EPS)(y))
        y = _conv(self.features, bias=False)(y)
        y = nn.GroupNorm(num_groups=g, epsilon=GN_EPS)(y)
        if self.stride != 1 or x.shape[-1] != self.features:
            x = _conv(self.features, k=1, stride=self.stride, bias=False, name="proj")(x)
            x = nn.GroupNorm(num_groups=g, epsilon=GN_EPS, name="proj_norm")(x)
        return nn.relu(x + y)


class BaseEncoder(nn.Module):
    """images (normalised) [B, H, W, 3] -> features at 1/4, 1/8, 1/16, 1/32."""

    config: BaseNetConfig

    @nn.compact
    def __call__(self, x: jax.Array) -> list[jax.Array]:
        c = self.config
        x = _conv(c.stem_width, stride=2, bias=False, name="stem")(x)
        x = nn.relu(nn.GroupNorm(num_groups=min(c.norm_groups, c.stem_width), epsilon=GN_EPS,
                                 name="stem_norm")(x))
        feats = []
        for s, (w, n) in enumerate(zip(c.stage_widths, c.stage_blocks, strict=True)):
            for b in range(n):
                x = Block(w, 2 if b == 0 else 1, c.norm_groups, name=f"stage{s}_{b}")(x)
            feats.append(x)
        return feats


class BaseDecoder(nn.Module):
    """(features, normalised images) -> u in (0, 1) [B, H, W] (bounded log-depth)."""

    config: BaseNetConfig

    @nn.compact
    def __call__(self, feats: list[jax.Array], images: jax.Array) -> jax.Array:
        c = self.config
        n = len(feats)
        x = nn.elu(_conv(c.decoder_widths[-1], name=f"lateral{n - 1}")(feats[-1]))
        for i in range(n - 2, -1, -1):
            x = upsample2x(nn.elu(_conv(c.decoder_widths[i], name=f"up{i}")(x)))
            x = jnp.concatenate([x, feats[i]], axis=-1)
            x = nn.elu(_conv(c.decoder_widths[i], name=f"fuse{i}")(x))
        bias = nn.initializers.constant(depth_to_logit(c.init_depth, c.min_depth, c.max_depth))
        logit = nn.Conv(1, (3, 3), padding=((1, 1), (1, 1)), bias_init=bias, name="head")(x)
        # Mask from the decoder features and the image's full-resolution pixels in each cell.
        g = jnp.concatenate([x, space_to_depth(images, UPSAMPLE)], axis=-1)
        g = nn.relu(_conv(c.guide_width, k=1, name="guide0")(g))
        mask = _conv(9 * UPSAMPLE * UPSAMPLE, k=1, name="guide1")(g)
        u = convex_upsample(jax.nn.sigmoid(logit), mask, UPSAMPLE)
        return u[..., 0]


class BaseDepthNet(nn.Module):
    """images [B, H, W, 3] in [0, 1] -> depth [B, H, W] metres in [min_depth, max_depth]."""

    config: BaseNetConfig

    def setup(self):
        self.encoder = BaseEncoder(self.config)
        self.decoder = BaseDecoder(self.config)

    def __call__(self, images: jax.Array) -> jax.Array:
        x = (images - IMAGE_MEAN) / IMAGE_STD
        u = self.decoder(self.encoder(x), x)
        return u_to_depth(u, self.config.min_depth, self.config.max_depth)
