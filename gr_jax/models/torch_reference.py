"""`BaseDepthNet` written in PyTorch (needs torch): the reference the import path is tested
against, and a starting point for training gr_jax_base-compatible weights in PyTorch.

`TorchBaseDepthNet(config)(images [B, 3, H, W] in [0, 1]) -> depth [B, H, W]` computes the
same function as `gr_jax.models.base_network.BaseDepthNet` on `images.permute(0, 2, 3, 1)`
once its state_dict is converted by `gr_jax.models.torch_import.from_torch_state_dict`.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from gr_jax.models.base_network import GN_EPS, UPSAMPLE, BaseNetConfig
from gr_jax.models.network import IMAGE_MEAN, IMAGE_STD


def _conv(cin: int, cout: int, k: int = 3, stride: int = 1, bias: bool = True) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=bias)


class Block(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int, groups: int):
        super().__init__()
        g = min(groups, cout)
        self.conv0 = _conv(cin, cout, stride=stride, bias=False)
        self.norm0 = nn.GroupNorm(g, cout, eps=GN_EPS)
        self.conv1 = _conv(cout, cout, bias=False)
        self.norm1 = nn.GroupNorm(g, cout, eps=GN_EPS)
        self.project = stride != 1 or cin != cout
        if self.project:
            self.proj = _conv(cin, cout, k=1, stride=stride, bias=False)
            self.proj_norm = nn.GroupNorm(g, cout, eps=GN_EPS)

    def forward(self, x):
        y = self.norm1(self.conv1(F.relu(self.norm0(self.conv0(x)))))
        if self.project:
            x = self.proj_norm(self.proj(x))
        return F.relu(x + y)


class Encoder(nn.Module):
    def __init__(self, c: BaseNetConfig):
        super().__init__()
        self.stem = _conv(3, c.stem_width, stride=2, bias=False)
        self.stem_norm = nn.GroupNorm(min(c.norm_groups, c.stem_width), c.stem_width,
                                      eps=GN_EPS)
        self.names = []
        cin = c.stem_width
        for s, (w, n) in enumerate(zip(c.stage_widths, c.stage_blocks, strict=True)):
            stage = []
            for b in range(n):
                self.add_module(f"stage{s}_{b}", Block(cin, w, 2 if b == 0 else 1,
                                                       c.norm_groups))
                stage.append(f"stage{s}_{b}")
                cin = w
            self.names.append(stage)

    def forward(self, x):
        x = F.relu(self.stem_norm(self.stem(x)))
        feats = []
        for stage in self.names:
            for name in stage:
                x = getattr(self, name)(x)
            feats.append(x)
        return feats


def space_to_depth(x, f: int):
    """[B, C, H, W] -> [B, f*f*C, H/f, W/f], channels ordered (dy, dx, c) as the Flax one."""
    B, C, H, W = x.shape
    x = x.reshape(B, C, H // f, f, W // f, f).permute(0, 3, 5, 1, 2, 4)
    return x.reshape(B, f * f * C, H // f, W // f)


def convex_upsample(x, mask, f: int):
    """x [B, C, h, w], mask [B, 9*f*f, h, w] (order (k, dy, dx)) -> [B, C, h*f, w*f]."""
    B, C, h, w = x.shape
    weights = torch.softmax(mask.reshape(B, 9, f, f, h, w), dim=1)
    p = F.pad(x, (1, 1, 1, 1), mode="replicate")
    nb = torch.stack([p[:, :, i:i + h, j:j + w] for i in range(3) for j in range(3)], dim=1)
    up = torch.einsum("bkyxhw,bkchw->bchywx", weights, nb)
    return up.reshape(B, C, h * f, w * f)


class Decoder(nn.Module):
    def __init__(self, c: BaseNetConfig):
        super().__init__()
        n = len(c.stage_widths)
        d = c.decoder_widths
        self.n = n
        self.add_module(f"lateral{n - 1}", _conv(c.stage_widths[-1], d[-1]))
        for i in range(n - 2, -1, -1):
            self.add_module(f"up{i}", _conv(d[i + 1], d[i]))
            self.add_module(f"fuse{i}", _conv(d[i] + c.stage_widths[i], d[i]))
        self.head = _conv(d[0], 1)
        self.guide0 = _conv(d[0] + 3 * UPSAMPLE * UPSAMPLE, c.guide_width, k=1)
        self.guide1 = _conv(c.guide_width, 9 * UPSAMPLE * UPSAMPLE, k=1)

    def forward(self, feats, images):
        x = F.elu(getattr(self, f"lateral{self.n - 1}")(feats[-1]))
        for i in range(self.n - 2, -1, -1):
            x = F.interpolate(F.elu(getattr(self, f"up{i}")(x)), scale_factor=2, mode="nearest")
            x = F.elu(getattr(self, f"fuse{i}")(torch.cat([x, feats[i]], dim=1)))
        logit = self.head(x)
        g = F.relu(self.guide0(torch.cat([x, space_to_depth(images, UPSAMPLE)], dim=1)))
        u = convex_upsample(torch.sigmoid(logit), self.guide1(g), UPSAMPLE)
        return u[:, 0]


class TorchBaseDepthNet(nn.Module):
    """images [B, 3, H, W] in [0, 1] -> depth [B, H, W] metres in [min_depth, max_depth]."""

    def __init__(self, config: BaseNetConfig | None = None):
        super().__init__()
        self.config = config or BaseNetConfig()
        self.encoder = Encoder(self.config)
        self.decoder = Decoder(self.config)

    def forward(self, images):
        x = (images - IMAGE_MEAN) / IMAGE_STD
        u = self.decoder(self.encoder(x), x)
        lo, hi = math.log(self.config.min_depth), math.log(self.config.max_depth)
        return torch.exp(lo + (hi - lo) * u)
