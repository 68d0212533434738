"""Named, deterministic synthetic splits.

- `train`: 48 random rooms (seeds 1000+), 80 frames each, mixed motions, train photographs.
- `val`: the sequences for tuning and model selection, val photographs, seeds 5000+, one per
  kind of test sequence under the same names: mav (real MH_04 motion from 75 s; the first, so
  `list_sequences("val")[0]` stays the demo's sequence), handheld, fast, lowtex,
  degenerate_rotation, degenerate_static. Rooms, motions and photographs are not those of
  `test`, so a choice made on val is not a choice made on test.
- `test`: rooms with seeds 9000+ and test photographs, none of which `train` or `val` uses:
  handheld, mav (real MH_04 motion from 50 s), fast (motion blur), lowtex (low-texture room),
  degenerate_rotation (long pure-rotation segments), degenerate_static (static segments).
"""

from __future__ import annotations

import dataclasses

FPS = 30.0
SPLITS = ("train", "val", "test")


@dataclasses.dataclass(frozen=True)
class SequenceSpec:
    """Everything that determines a synthetic sequence (besides image size and length)."""

    split: str
    name: str
    room_seed: int
    style: str  # scenes.STYLES
    texture_group: str  # textures.PHOTO_GROUPS
    motion: str  # handheld | fast | mav | rotation | static
    motion_seed: int
    num_frames: int
    mav_start: float = 0.0  # MH_04 seconds, for motion == "mav"
    exposure: float = 0.0  # seconds of motion blur
    blur_samples: int = 1


def _train() -> list[SequenceSpec]:
    motions = ("handheld", "handheld", "fast", "rotation", "handheld", "static")
    styles = ("furnished", "furnished", "open", "furnished", "lowtex", "open")
    return [SequenceSpec("train", f"room_{i:03d}", 1000 + i, styles[i % 6], "train",
                         motions[i % 6], 2000 + i, 80) for i in range(48)]


def _val() -> list[SequenceSpec]:
    # mav was the only val sequence until 2026-12-22; its spec is unchanged
    return [
        SequenceSpec("val", "mav", 5000, "open", "val", "mav", 5001, 400, mav_start=75.0),
        SequenceSpec("val", "handheld", 5002, "furnished", "val", "handheld", 5102, 400),
        SequenceSpec("val", "fast", 5003, "furnished", "val", "fast", 5103, 300,
                     exposure=0.012, blur_samples=5),
        SequenceSpec("val", "lowtex", 5004, "lowtex", "val", "handheld", 5104, 400),
        SequenceSpec("val", "degenerate_rotation", 5005, "furnished", "val", "rotation",
                     5105, 400),
        SequenceSpec("val", "degenerate_static", 5006, "furnished", "val", "static", 5106,
                     400),
    ]


def _test() -> list[SequenceSpec]:
    return [
        SequenceSpec("test", "handheld", 9000, "furnished", "test", "handheld", 9100, 450),
        SequenceSpec("test", "mav", 9001, "open", "test", "mav", 9101, 600, mav_start=50.0),
        SequenceSpec("test", "fast", 9002, "furnished", "test", "fast", 9102, 300,
                     exposure=0.012, blur_samples=5),
        SequenceSpec("test", "lowtex", 9003, "lowtex", "test", "handheld", 9103, 450),
        SequenceSpec("test", "degenerate_rotation", 9004, "furnished", "test", "rotation",
                     9104, 400),
        SequenceSpec("test", "degenerate_static", 9005, "furnished", "test", "static",
                     9105, 400),
    ]


_SPECS: dict[str, dict[str, SequenceSpec]] = {
    split: {s.name: s for s in make()} for split, make in
    (("train", _train), ("val", _val), ("test", _test))
}


def _check_split(split: str) -> None:
    if split not in _SPECS:
        raise ValueError(f"split: expected one of {SPLITS}, got {split!r}")


def list_sequences(split: str) -> list[str]:
    """Names of the sequences in `split` ("train", "val" or "test")."""
    _check_split(split)
    return list(_SPECS[split])


def get_spec(split: str, name: str) -> SequenceSpec:
    """The spec of one named sequence."""
    _check_split(split)
    if name not in _SPECS[split]:
        raise ValueError(f"name: {split} has no sequence {name!r}; "
                         f"choose from {list_sequences(split)}")
    return _SPECS[split][name]
