"""The gr_jax depth network: residual encoder + U-Net decoder, sigmoid disparity -> metric depth.

Parameters live under two top-level groups, `encoder` and `decoder`, so refinement can freeze
either one (the paper freezes DPT's decoder); see `gr_jax.models.groups`.
"""

from __future__ import annotations

import dataclasses
import math

import flax.linen as nn
import jax
import jax.numpy as jnp

from gr_jax.models.layers import ConvNorm, DecoderConv, ResBlock, upsample2x

IMAGE_MEAN = 0.45
IMAGE_STD = 0.225


@dataclasses.dataclass(frozen=True)
class DepthNetConfig:
    """Architecture and output range; (height, width) is the network input resolution."""

    height: int = 96
    width: int = 128
    # Stem at 1/2 resolution, then one stage per further halving (1/4 ... 1/32).
    encoder_widths: tuple[int, ...] = (24, 32, 48, 64, 96)
    blocks_per_stage: int = 1
    # Decoder widths at 1/1, 1/2, ... (Monodepth2's order), one per encoder level.
    decoder_widths: tuple[int, ...] = (16, 24, 32, 48, 64)
    norm_groups: int = 8
    min_depth: float = 0.1
    max_depth: float = 10.0
    # The untrained network predicts about this depth everywhere (sets the last conv's bias).
    init_depth: float = 2.0

    def __post_init__(self):
        levels = len(self.encoder_widths)
        if len(self.decoder_widths) != levels:
            raise ValueError(f"decoder_widths needs {levels} entries, got {self.decoder_widths}")
        step = 2 ** levels
        if self.height % step or self.width % step:
            raise ValueError(f"height/width ({self.height}, {self.width}) must be multiples "
                             f"of {step} for {levels} encoder levels")
        if not 0 < self.min_depth < self.init_depth < self.max_depth:
            raise ValueError("need 0 < min_depth < init_depth < max_depth")

    @classmethod
    def from_dict(cls, d: dict) -> DepthNetConfig:
        """Inverse of `dataclasses.asdict` (lists from JSON become tuples)."""
        return config_from_dict(cls, d)


def config_from_dict(cls, d: dict):
    """A network config dataclass from its `dataclasses.asdict` dict (JSON lists -> tuples)."""
    unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown keys {sorted(unknown)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def disp_to_depth(disp: jax.Array, min_depth: float, max_depth: float) -> jax.Array:
    """Monodepth2: sigmoid output in [0, 1] -> depth in [min_depth, max_depth]."""
    min_disp, max_disp = 1.0 / max_depth, 1.0 / min_depth
    return 1.0 / (min_disp + (max_disp - min_disp) * disp)


def depth_to_sigmoid_logit(depth: float, min_depth: float, max_depth: float) -> float:
    """The pre-sigmoid value whose `disp_to_depth` is `depth`."""
    min_disp, max_disp = 1.0 / max_depth, 1.0 / min_depth
    s = (1.0 / depth - min_disp) / (max_disp - min_disp)
    return math.log(s / (1.0 - s))


class Encoder(nn.Module):
    """Residual encoder; returns features at 1/2, 1/4, ..., 1/2^L resolution."""

    widths: tuple[int, ...]
    blocks_per_stage: int
    groups: int

    @nn.compact
    def __call__(self, x: jax.Array) -> list[jax.Array]:
        x = ConvNorm(self.widths[0], stride=2, groups=self.groups)(x)
        feats = [x]
        for w in self.widths[1:]:
            for b in range(self.blocks_per_stage):
                x = ResBlock(w, stride=2 if b == 0 else 1, groups=self.groups)(x)
            feats.append(x)
        return feats


class Decoder(nn.Module):
    """U-Net decoder with skip connections (Monodepth2 layout); returns sigmoid disp [B, H, W]."""

    widths: tuple[int, ...]
    out_bias: float

    @nn.compact
    def __call__(self, feats: list[jax.Array]) -> jax.Array:
        x = feats[-1]
        for i in range(len(self.widths) - 1, -1, -1):
            x = upsample2x(DecoderConv(self.widths[i])(x))
            if i > 0:
                x = jnp.concatenate([x, feats[i - 1]], axis=-1)
            x = DecoderConv(self.widths[i])(x)
        logit = nn.Conv(1, (3, 3), bias_init=nn.initializers.constant(self.out_bias))(x)
        return jax.nn.sigmoid(logit[..., 0])


class DepthNet(nn.Module):
    """images [B, H, W, 3] in [0, 1] -> depth [B, H, W] metres in [min_depth, max_depth]."""

    config: DepthNetConfig

    def setup(self):
        c = self.config
        self.encoder = Encoder(c.encoder_widths, c.blocks_per_stage, c.norm_groups)
        self.decoder = Decoder(c.decoder_widths,
                               depth_to_sigmoid_logit(c.init_depth, c.min_depth, c.max_depth))

    def __call__(self, images: jax.Array) -> jax.Array:
        disp = self.decoder(self.encoder((images - IMAGE_MEAN) / IMAGE_STD))
        return disp_to_depth(disp, self.config.min_depth, self.config.max_depth)
