"""`open_sequence`: a dataset folder (format detected from its layout) or a synthetic name."""

from __future__ import annotations

from pathlib import Path

from gr_jax.data.euroc import read_euroc
from gr_jax.data.images import image_files, read_images
from gr_jax.data.scannet import read_scannet
from gr_jax.data.sequence import Sequence, frame_range
from gr_jax.data.tum import read_tum

LAYOUTS = ("a TUM (rgb.txt), EuRoC (mav0/) or ScanNet (color/ with intrinsic/ or pose/) "
           "folder, or a folder of images (or of images/ or rgb/ with images)")


def is_tum(path) -> bool:
    """Whether path is a TUM RGB-D folder (holds rgb.txt), as `open_sequence` detects it: the
    readers' TUM-only options (use_depth, drop_unmatched) apply to such a folder alone."""
    return not str(path).startswith("synthetic:") and (Path(path) / "rgb.txt").is_file()


def open_sequence(path, *, start: int = 0, frames: int | None = None, **kwargs) -> Sequence:
    """Open a dataset folder, detecting its format: TUM (rgb.txt), EuRoC (mav0/), ScanNet
    (color/ + intrinsic/ or pose/), else a plain folder of images (its own, or those of
    images/ or rgb/; `gr_jax.data.images`); or `synthetic:<split>/<name>` for the built-in
    benchmark. Frames `start` .. `start + frames - 1` of it (`frame_range`); a synthetic
    sequence is rendered to `start + frames` frames (a prefix of the canonical one).
    kwargs go to the reader (`load_sequence` for synthetic: width, height, num_frames)."""
    return frame_range(_open(path, start, frames, kwargs), start, frames)


def _open(path, start: int, frames: int | None, kwargs: dict) -> Sequence:
    if str(path).startswith("synthetic:"):
        from gr_jax.data.synthetic import load_sequence

        split, name = synthetic_name(str(path)[len("synthetic:"):])
        if frames is not None:
            kwargs = {**kwargs, "num_frames": start + frames}
        return load_sequence(split, name, **kwargs)
    p = Path(path)
    if not p.is_dir():
        what = "not a folder" if p.exists() else "no such folder"
        raise FileNotFoundError(f"sequence {p} is not a directory ({what}); pass {LAYOUTS}, "
                                "or synthetic:SPLIT/NAME")
    if is_tum(p):
        return read_tum(p, **kwargs)
    if (p / "mav0").is_dir() or (p.name == "mav0" and any(p.glob("cam*/data.csv"))):
        return read_euroc(p, **kwargs)
    if (p / "color").is_dir() and ((p / "pose").is_dir() or (p / "intrinsic").is_dir()):
        return read_scannet(p, **kwargs)  # pose/ is ground truth: SLAM runs without it
    if image_files(p):
        return read_images(p, **kwargs)
    raise ValueError(f"sequence {p} is not {LAYOUTS}; pass the folder that holds one of those")


def synthetic_name(spec: str, prefix: str = "synthetic:") -> tuple[str, str]:
    """(split, name) of the synthetic sequence spec "SPLIT/NAME"; ValueError (one line, naming
    what exists) if there is none. prefix: how the caller's users write it, for the message."""
    from gr_jax.data.synthetic import list_sequences
    from gr_jax.data.synthetic.splits import SPLITS

    split, _, name = spec.partition("/")
    if split not in SPLITS or name not in list_sequences(split):
        known = f"{split} has {list_sequences(split)}" if split in SPLITS else \
            f"splits are {', '.join(SPLITS)}"
        raise ValueError(f"sequence {prefix}{spec}: no such synthetic sequence ({known}); pass "
                         f"{prefix}SPLIT/NAME as `gr-jax make-synthetic --list` shows")
    return split, name
