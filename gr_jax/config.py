"""Config tree (dataclasses) + YAML files + `section.key=value` overrides.

An ablation row is a YAML file that overrides some fields of the defaults, e.g.

    losses:
      weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2}
    refine:
      lr: 1.0e-4
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from gr_jax.losses.registry import LossConfig
from gr_jax.slam.config import SlamConfig


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """Online refinement (paper Sec. 3.2 / 4.1 and Alg. 1)."""

    keyframe_translation: float = 0.05  # metres from the last keyframe
    frame_translation: float = 0.01  # metres from the last refined frame
    keyframe_queue_len: int = 11
    frame_queue_len: int = 2
    keyframe_offsets: tuple[int, ...] = (-9, -6, -3, 1)  # A_i over the keyframe queue
    frame_keyframes: int = 3  # recent keyframes in a per-frame snippet
    keyframe_steps: int = 3  # K*
    frame_steps: int = 1  # K
    per_frame: bool = True
    lr: float = 3e-4  # tuned on val (results/refine_oracle_val_lr*.md); paper: 1e-5 (DPT)
    freeze: tuple[str, ...] = ("decoder",)
    max_map_points: int = 512
    min_sources: int = 1  # fewer valid sources than this: no step


@dataclasses.dataclass(frozen=True)
class OracleConfig:
    """Stand-in for filtered SLAM points: ground-truth depth at a fraction of pixels, noisy."""

    point_fraction: float = 0.015
    depth_noise: float = 0.01  # relative (multiplicative) noise sigma
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class TSDFConfig:
    """Global mapping of the refined depth (paper Alg. 1, last step)."""

    voxel_size: float = 0.02
    truncation_voxels: float = 3.0
    frame_stride: int = 1  # fuse every n-th frame
    depth_max: float = 6.0
    tau: float = 0.05  # F-score threshold (m)


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Depth evaluation range: ground-truth pixels outside (min_depth, max_depth) are ignored."""

    min_depth: float = 0.1
    max_depth: float = 10.0  # TUM / Monodepth2 indoor cap


@dataclasses.dataclass(frozen=True)
class Config:
    refine: RefineConfig = RefineConfig()
    losses: LossConfig = LossConfig()
    oracle: OracleConfig = OracleConfig()
    tsdf: TSDFConfig = TSDFConfig()
    eval: EvalConfig = EvalConfig()
    slam: SlamConfig = SlamConfig()
    model: str = "gr_jax_small"


def _build(cls, d: dict[str, Any] | None):
    d = dict(d or {})
    if cls is LossConfig:
        return LossConfig.from_dict(d)
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(d) - set(names)
    if unknown:
        raise ValueError(f"config: unknown keys {sorted(unknown)} for {cls.__name__} "
                         f"(known: {sorted(names)})")
    kw = {}
    for k, v in d.items():
        default = getattr(cls(), k)
        if dataclasses.is_dataclass(default):
            kw[k] = _build(type(default), v)
        elif isinstance(default, tuple):
            kw[k] = tuple(v) if isinstance(v, list | tuple) else (v,)
        else:
            kw[k] = type(default)(v) if default is not None else v
    return cls(**kw)


def to_dict(cfg) -> dict[str, Any]:
    """Config -> plain dict (weights as a mapping), for manifests and reports."""
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if isinstance(v, LossConfig):
            d = dataclasses.asdict(v)
            d["weights"] = dict(v.weights)
            out[f.name] = d
        elif dataclasses.is_dataclass(v):
            out[f.name] = to_dict(v)
        else:
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) \
            and k != "weights" else v
    return out


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()):
    """Defaults <- YAML file <- `a.b=value` overrides (values parsed as YAML)."""
    d = to_dict(Config())
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"config file {p} not found")
        try:
            loaded = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError as e:
            raise ValueError(f"config file {p}: invalid YAML ({e})") from e
        d = _merge(d, loaded)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r}: expected key.path=value")
        key, value = item.split("=", 1)
        node = d
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = yaml.safe_load(value)
    return _build(Config, d)
