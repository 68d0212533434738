"""Config tree (dataclasses) + YAML files + `section.key=value` overrides.

An ablation row is a YAML file that overrides some fields of the defaults, e.g.

    losses:
      weights: {photometric: 1.0, smoothness: 1.0e-4, map_point: 5.0e-2}
    refine:
      lr: 1.0e-4

`load_config(path, ["refine.lr=1e-4", ...])` checks every key and value against the dataclass
fields (`gr_jax.config_tree`): unknown keys name the valid ones, a wrong type names the
key, the value and the expected type.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

from gr_jax.config_tree import FIELD_CHECKS, ConfigError, load, to_dict
from gr_jax.losses.registry import LOSSES, LossConfig
from gr_jax.slam.config import SlamConfig

__all__ = ["Config", "ConfigError", "load_config", "to_dict"]


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """Online refinement (paper Sec. 3.2 / 4.1 and Alg. 1)."""

    keyframe_translation: float = 0.05  # metres from the last keyframe
    frame_translation: float = 0.01  # metres from the last refined frame
    keyframe_queue_len: int = 11
    frame_queue_len: int = 2
    keyframe_offsets: tuple[int, ...] = (-9, -6, -3, 1)  # A_i over the keyframe queue
    frame_keyframes: int = 3  # recent keyframes in a per-frame snippet
    # K* and K, tuned for gr_jax_base on val (experiments/results/refine_oracle_val_s14.md): 6 / 2
    # refine further than 3 / 1 (mean refined AbsRel 0.039 against 0.061); a keyframe's 6 steps
    # take about what its 3 took before conv_jit (1.69 against 1.73 s), a frame's 2 about 1.3x
    keyframe_steps: int = 6  # K*
    frame_steps: int = 2  # K
    per_frame: bool = True
    lr: float = 3e-4  # tuned on val (results/refine_oracle_val_lr*.md); paper: 1e-5 (DPT)
    # the paper freezes DPT's decoder for speed and stability; gr_jax_base refined further on
    # val with both groups trained at 6 / 2 steps (mean 0.039 against 0.047 frozen; a tie at
    # 3 / 1); refine.freeze: [decoder] is the paper's (experiments/configs/paper_schedule.yaml)
    freeze: tuple[str, ...] = ()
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
    # Which depth is fused: "online", each frame's refined depth as it was saved (Alg. 1), or
    # "final", every frame re-predicted by the model at the end of the sequence, so frames seen
    # before refinement had fixed the scale do not leave surfaces later ones cannot carve away.
    depth: str = "online"
    # "online" fuses only the frames whose depth was saved after at least this many refinement
    # steps had run: the frames before the first step carry the pretrained network's depth,
    # whose scale (in oracle mode) and shape later frames do not carve away. When refinement never
    # steps (a static or rotation-only clip) every frame is fused. 0: fuse every frame.
    min_refine_steps: int = 1
    # ... and whose depth agrees with the frame's own map points (SLAM's, or the oracle's): the
    # median ratio at the points within [1 / r, r] (frames with fewer than 5 points pass). The
    # first keyframe steps can overshoot: with gr_jax_base, the demo clip's frame 0 sat at 0.70x
    # its ground truth and frame 1 at 1.46x, and with them 43 % of the mesh's surface lay over
    # 0.3 m off (experiments/results/fusion_check_s14.md). null: no check.
    max_point_ratio: float | None = 1.25
    capacity_blocks: int = 8192  # block pool (8^3 voxels each; 80 MiB at 8192)
    evict: str | None = "host"  # when the pool fills: far blocks to host memory, "drop", or null
    frame_blocks: int = 4096  # most blocks one frame may touch (MAV views of a hall: 8192)


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Depth evaluation range: ground-truth pixels outside (min_depth, max_depth) are ignored."""

    min_depth: float = 0.1
    max_depth: float = 10.0  # TUM / Monodepth2 indoor cap

    def __post_init__(self):
        if not 0.0 <= self.min_depth < self.max_depth:
            raise ValueError(f"expected 0 <= min_depth < max_depth, got min_depth="
                             f"{self.min_depth}, max_depth={self.max_depth}")


@dataclasses.dataclass(frozen=True)
class Config:
    refine: RefineConfig = RefineConfig()
    losses: LossConfig = LossConfig()
    oracle: OracleConfig = OracleConfig()
    tsdf: TSDFConfig = TSDFConfig()
    eval: EvalConfig = EvalConfig()
    slam: SlamConfig = SlamConfig()
    model: str = "gr_jax_base"  # = models.DEFAULT_MODEL; gr_jax_small is the tests' (faster)


# Checks the types cannot say, run on every load (gr_jax.config_tree.FIELD_CHECKS).
def _check_loss_terms(weights: tuple[tuple[str, float], ...]) -> None:
    if not weights:
        raise ValueError(f"no loss term, refinement would do nothing; give at least one of "
                         f"{', '.join(sorted(LOSSES))}")
    unknown = sorted({name for name, _ in weights} - set(LOSSES))
    if unknown:
        raise ValueError(f"unknown terms {unknown}; registered: {', '.join(sorted(LOSSES))}")


def _one_of(*choices: str):
    def check(value: str) -> None:
        if value not in choices:
            raise ValueError(f"expected one of {', '.join(map(repr, choices))}")
    return check


def _at_least(low: float, strict: bool = False):
    def check(value: float) -> None:
        if value < low or (strict and value == low):
            raise ValueError(f"expected {'>' if strict else '>='} {low}")
    return check


def _check_offsets(offsets: tuple[int, ...]) -> None:
    if 0 in offsets:
        raise ValueError("0 would be the target itself; offsets are relative to it")


def _check_fraction(value: float) -> None:
    if not 0.0 < value <= 1.0:
        raise ValueError("expected a fraction in (0, 1]")


FIELD_CHECKS[(LossConfig, "weights")] = _check_loss_terms
FIELD_CHECKS[(LossConfig, "consistency_reduce")] = _one_of("min", "mean")
FIELD_CHECKS[(TSDFConfig, "depth")] = _one_of("online", "final")
FIELD_CHECKS[(TSDFConfig, "evict")] = lambda v: v is None or _one_of("host", "drop")(v)
FIELD_CHECKS[(RefineConfig, "keyframe_offsets")] = _check_offsets
FIELD_CHECKS[(OracleConfig, "point_fraction")] = _check_fraction
# Values that could only fail later, mid-run, with a message far from the cause.
for _cls, _names, _check in (
        (RefineConfig, ("keyframe_queue_len", "frame_queue_len", "lr"), _at_least(0, True)),
        (RefineConfig, ("keyframe_translation", "frame_translation", "keyframe_steps",
                        "frame_steps", "frame_keyframes", "max_map_points", "min_sources"),
         _at_least(0)),
        (OracleConfig, ("depth_noise",), _at_least(0)),
        (TSDFConfig, ("min_refine_steps",), _at_least(0)),
        (TSDFConfig, ("max_point_ratio",), lambda v: v is None or _at_least(1, True)(v)),
        (TSDFConfig, ("voxel_size", "truncation_voxels", "depth_max", "tau", "frame_stride",
                      "capacity_blocks", "frame_blocks"),
         _at_least(0, True)),
        (EvalConfig, ("min_depth", "max_depth"), _at_least(0, True))):
    for _name in _names:
        FIELD_CHECKS[(_cls, _name)] = _check


def load_config(path: str | Path | None = None,
                overrides: Iterable[str] | None = ()) -> Config:
    """Config defaults <- YAML file <- `a.b=value` overrides (values parsed as YAML)."""
    return load(Config(), path, overrides)
