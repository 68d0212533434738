"""Named variants of the synthetic sequences, for tuning panels and benchmarks:
`split/name[:frames][@expS][@style][@mavS]`.

`:400` takes the first 400 frames (a longer prefix of a train room follows the same trajectory
generator); on train rooms only, `@exp0.012` re-renders with 0.012 s of motion blur (5
samples, as test/fast), `@furnished` in another scene style (`scenes.STYLES`), and `@mav20`
flies the room with the real MAV motion of EuRoC MH_04 from 20 s (val/mav flies 75 s on,
test/mav 50 s on; the train split has no MAV room of its own). Variants are rendered once into
the gr_jax cache's `synthetic/diagnose/`.
"""

from __future__ import annotations

import dataclasses

from gr_jax.data.sequence import cache_dir
from gr_jax.data.synthetic.dataset import FRAME_T0, SyntheticSequence, load_sequence, load_spec
from gr_jax.data.synthetic.motions import check_mav_window
from gr_jax.data.synthetic.scenes import STYLES
from gr_jax.data.synthetic.splits import FPS, get_spec


def parse_name(name: str, exposure: float = 0.0, style: str | None = None
               ) -> tuple[str, str, int | None, float, str | None, float | None]:
    """`split/name[:frames][@expS][@style][@mavS]` -> (split, name, frames, exposure, style,
    mav_start); the name's own @ tags win over the given defaults. ValueError on a malformed
    name, an unknown split or sequence, or tags on a sequence that is not a train room."""
    base, *tags = name.split("@")
    mav_start = None
    for tag in tags:
        if tag.startswith("exp") and tag[3:]:
            exposure = float(tag[3:])
        elif tag.startswith("mav") and tag[3:]:
            mav_start = float(tag[3:])
        elif tag in STYLES:
            style = tag
        else:
            raise ValueError(f"sequence {name!r}: unknown tag @{tag} (expected @expS, @mavS or a "
                             f"style of {STYLES})")
    spec, _, frames = base.partition(":")
    if spec.count("/") != 1 or not (frames.isdigit() or not frames):
        raise ValueError(f"sequence {name!r}: expected split/name[:frames][@expS][@style]"
                         "[@mavS]")
    split, seq_name = spec.split("/")
    seq_spec = get_spec(split, seq_name)  # a one-line error for an unknown split or name
    if tags and split != "train":
        raise ValueError(f"sequence {name!r}: @ tags re-render train rooms only")
    if mav_start is not None:  # the window must lie inside MH_04, checked before rendering
        n = max(int(frames) if frames else 0, seq_spec.num_frames)
        try:
            check_mav_window(mav_start - FRAME_T0, FRAME_T0 + n / FPS + 0.5)
        except ValueError as e:
            raise ValueError(f"sequence {name!r}: {e}") from None
    return split, seq_name, int(frames) if frames else None, exposure, style, mav_start


def train_variant(seq_name: str, frames: int | None, exposure: float, style: str | None,
                  mav_start: float | None = None) -> SyntheticSequence:
    """A train room re-rendered with `exposure` s of motion blur (5 samples), in another scene
    style and/or flown with the real MAV motion (EuRoC MH_04) from `mav_start` s (same room
    seed and textures; the same trajectory unless mav_start), cached."""
    spec = get_spec("train", seq_name)
    tag = ""
    if mav_start is not None:
        spec = dataclasses.replace(spec, motion="mav", mav_start=mav_start)
        tag += f"_mav{mav_start:g}"
    if exposure > 0:
        spec = dataclasses.replace(spec, exposure=exposure, blur_samples=5)
        tag += f"_exp{exposure:g}"
    if style:
        spec = dataclasses.replace(spec, style=style)
        tag += f"_{style}"
    n = spec.num_frames if frames is None else frames
    folder = cache_dir() / "synthetic" / "diagnose" / f"{seq_name}_320x240_{n}{tag}"
    return load_spec(spec, folder, num_frames=n, progress=False)


def load_named(name: str, exposure: float = 0.0, style: str | None = None,
               frames: int | None = None) -> tuple[str, SyntheticSequence]:
    """(canonical name, sequence) of a named variant; `frames` applies where the name gives
    none, exposure and style to train rooms whose name has no such tag."""
    split, seq_name, n, exposure, style, mav_start = parse_name(name, exposure, style)
    n = frames if n is None else n
    canonical = f"{split}/{seq_name}" + (f":{n}" if n else "")
    if (exposure > 0 or style or mav_start is not None) and split == "train":
        canonical += (f"@exp{exposure:g}" if exposure > 0 else "") + \
            (f"@{style}" if style else "") + (f"@mav{mav_start:g}" if mav_start is not None else "")
        return canonical, train_variant(seq_name, n, exposure, style, mav_start)
    return canonical, load_sequence(split, seq_name, num_frames=n, progress=False)
