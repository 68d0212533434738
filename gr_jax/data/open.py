"""`open_sequence`: a dataset folder (format detected from its layout) or a synthetic name."""

from __future__ import annotations

from pathlib import Path

from gr_jax.data.euroc import read_euroc
from gr_jax.data.scannet import read_scannet
from gr_jax.data.sequence import Sequence
from gr_jax.data.tum import read_tum


def open_sequence(path, **kwargs) -> Sequence:
    """Open a dataset folder, detecting its format: TUM (rgb.txt), EuRoC (mav0/), ScanNet
    (color/ + intrinsic/ or pose/); or `synthetic:<split>/<name>` for the built-in benchmark.
    kwargs go to the reader (`load_sequence` for synthetic: width, height, num_frames)."""
    if str(path).startswith("synthetic:"):
        from gr_jax.data.synthetic import list_sequences, load_sequence
        from gr_jax.data.synthetic.splits import SPLITS

        split, _, name = str(path)[len("synthetic:"):].partition("/")
        if split not in SPLITS or name not in list_sequences(split):
            known = f"{split} has {list_sequences(split)}" if split in SPLITS else \
                f"splits are {', '.join(SPLITS)}"
            raise ValueError(f"sequence {path}: no such synthetic sequence ({known}); pass "
                             "synthetic:SPLIT/NAME as `gr-jax make-synthetic --list` shows")
        return load_sequence(split, name, **kwargs)
    p = Path(path)
    if not p.is_dir():
        what = "not a folder" if p.exists() else "no such folder"
        raise FileNotFoundError(f"sequence {p} is not a directory ({what}); pass a TUM, EuRoC "
                                "or ScanNet folder, or synthetic:SPLIT/NAME")
    if (p / "rgb.txt").is_file():
        return read_tum(p, **kwargs)
    if (p / "mav0").is_dir() or (p.name == "mav0" and any(p.glob("cam*/data.csv"))):
        return read_euroc(p, **kwargs)
    if (p / "color").is_dir() and ((p / "pose").is_dir() or (p / "intrinsic").is_dir()):
        return read_scannet(p, **kwargs)  # pose/ is ground truth: SLAM runs without it
    raise ValueError(f"sequence {p} is not a TUM (rgb.txt), EuRoC (mav0/) or ScanNet "
                     "(color/ with intrinsic/ or pose/) folder; pass the folder that holds one "
                     "of those")
