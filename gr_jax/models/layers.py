"""Building blocks of the depth network: conv + norm + activation, residual block, upsampling."""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp


def upsample2x(x: jax.Array) -> jax.Array:
    """Nearest-neighbour x2 upsampling, [B, H, W, C] -> [B, 2H, 2W, C]."""
    return jnp.repeat(jnp.repeat(x, 2, axis=1), 2, axis=2)


class ConvNorm(nn.Module):
    """3x3 zero-padded conv, optional GroupNorm, optional activation."""

    features: int
    stride: int = 1
    groups: int = 8
    act: bool = True

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = nn.Conv(self.features, (3, 3), strides=self.stride,
                    use_bias=self.groups == 0)(x)
        if self.groups:
            x = nn.GroupNorm(num_groups=min(self.groups, self.features))(x)
        return nn.relu(x) if self.act else x


class ResBlock(nn.Module):
    """ResNet basic block; a strided 1x1 projection on the shortcut when the shape changes."""

    features: int
    stride: int = 1
    groups: int = 8

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        y = ConvNorm(self.features, stride=self.stride, groups=self.groups)(x)
        y = ConvNorm(self.features, groups=self.groups, act=False)(y)
        if self.stride != 1 or x.shape[-1] != self.features:
            x = nn.Conv(self.features, (1, 1), strides=self.stride, use_bias=False)(x)
        return nn.relu(x + y)


class DecoderConv(nn.Module):
    """Monodepth2's decoder conv: 3x3 conv + ELU, no normalisation."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        return nn.elu(nn.Conv(self.features, (3, 3))(x))
