"""A plain folder of images (a phone clip's frames, a video dump, a photo set): reader.

Layout:
  *.png *.jpg *.jpeg *.bmp *.tif *.tiff   the frames (any case; names starting with `.` are
                       skipped); when the folder holds none, those of its `images/` (else `rgb/`)
  calibration.txt      optional: one line `fx fy cx cy [k1 k2 p1 p2 [k3]]` (OpenCV radtan
                       order, `#` comments allowed), the TUM reader's format
  groundtruth.txt      optional, TUM `timestamp tx ty tz qx qy qz qw` (T_wc); read only when
                       the file names are timestamps

Order and stamps: when every file name (without its extension) is a number, the names are
timestamps and give the order: seconds (`1305031102.175304.png`), or nanoseconds when above
1e11 (`1403636579763555584.png`, EuRoC's names); two names on one stamp are an error. Integer
names below 1e8 (`000000.png`, `000001.png`, as a video dump numbers its frames, or every 5th
frame's number) are frame numbers, not seconds: t = number / fps. Any other names are sorted
in natural order (`frame2` before `frame10`) and t = index / fps. `stamp_source` says which
rule was used.

Intrinsics, first found: the `intrinsics` argument, calibration.txt (distorted images are
undistorted as the TUM reader does), else a guess with a warning: fx = fy = 1.2 * max(W, H)
(COLMAP's prior for an unknown camera), principal point at the image centre. Every image must
have the first one's size. No depth.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from gr_jax.data.files import associate, read_calibration, read_image, remap, undistort_maps
from gr_jax.data.sequence import Frame, StampedSequence
from gr_jax.data.tum import read_trajectory
from gr_jax.geometry.camera import Intrinsics, intrinsics_numpy

FMT = "images"
EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
SUBFOLDERS = ("images", "rgb")
GUESS_FOCAL = 1.2  # x max(W, H): COLMAP's default focal length prior
NS_ABOVE = 1e11  # a stamp past the year 5000 in seconds is nanoseconds
FRAME_NUMBER_BELOW = 1e8  # an integer name below (before 1973 in Unix seconds): a frame number
_NUMBER = re.compile(r"\d+(\.\d*)?|\.\d+")


def natural_key(name: str) -> tuple:
    """Sort key putting `frame2` before `frame10` (digit runs compare as numbers, case ignored)."""
    parts = re.split(r"(\d+)", name)
    return (tuple(int(p) if k % 2 else p.lower() for k, p in enumerate(parts)), name)


def image_files(root: Path) -> list[Path]:
    """The folder's images, else those of root/images or root/rgb (unsorted); [] when none."""
    for folder in (root, *(root / s for s in SUBFOLDERS)):
        if folder.is_dir():
            files = [p for p in folder.iterdir() if p.suffix.lower() in EXTENSIONS
                     and not p.name.startswith(".") and p.is_file()]
            if files:
                return files
    return []


def _stamps(files: list[Path], fps: float) -> tuple[list[Path], np.ndarray, str]:
    """(files in frame order, stamps [N] seconds, "file names" | "fps") by the module's rules."""
    stems = [p.stem for p in files]
    if not all(_NUMBER.fullmatch(s) for s in stems):
        files = sorted(files, key=lambda p: natural_key(p.name))
        seen: dict[str, Path] = {}
        for f in files:  # frame_0001.png and frame_0001.jpg
            if (a := seen.setdefault(f.stem.lower(), f)) is not f:
                raise ValueError(f"{FMT}: {a.name} and {f.name} in {f.parent} are one frame "
                                 "under two names; keep one of the two")
        return files, np.arange(len(files)) / fps, "fps"
    integer = all(s.isdigit() for s in stems)
    values = [int(s) if integer else float(s) for s in stems]
    order = sorted(range(len(files)), key=lambda k: (values[k], files[k].name))
    files, values = [files[k] for k in order], [values[k] for k in order]
    for a, b, va, vb in zip(files, files[1:], values, values[1:], strict=False):
        if va == vb:
            raise ValueError(f"{FMT}: {a.name} and {b.name} in {a.parent} are one timestamp "
                             f"({va}); keep one of the two")
    if integer and max(values) < FRAME_NUMBER_BELOW:
        return files, np.array(values, np.float64) / fps, "fps"
    if max(values) > NS_ABOVE:
        return files, np.array([v / 1e9 for v in values], np.float64), "file names"
    return files, np.array(values, np.float64), "file names"


def _check_sizes(files: list[Path], size: tuple[int, int]) -> None:
    """One-line ValueError naming the first image of another size than `size` (W, H), read
    from the file headers (PIL opens them lazily: ~0.1 ms a file), so a run stops before it
    starts rather than at that frame. Headers PIL cannot read are left to `read_image`."""
    from PIL import Image

    for path in files[1:]:
        try:
            with Image.open(path) as im:
                got = im.size
        except Exception:  # noqa: BLE001 - a corrupt file is reported when its frame loads
            continue
        if got != size:
            raise _size_error(path, got, files[0], size)


def _size_error(path: Path, got: tuple[int, int], first: Path, size: tuple[int, int]
                ) -> ValueError:
    """The one-line error for an image of (W, H) `got` in a sequence of `size`."""
    return ValueError(f"{FMT}: {path} is {got[0]}x{got[1]}, the sequence's first image "
                      f"({first.name}) is {size[0]}x{size[1]}; every image of a sequence must "
                      "have one size")


def _guess_intrinsics(root: Path, size: tuple[int, int]) -> np.ndarray:
    W, H = size
    f = GUESS_FOCAL * max(W, H)
    warnings.warn(f"{FMT}: no calibration.txt in {root}; guessing fx = fy = {f:g} (1.2 x the "
                  f"larger image side) and the principal point at the image centre: the "
                  f"trajectory and map are only as good as that guess, so write the camera's "
                  f"'fx fy cx cy [k1 k2 p1 p2 [k3]]' into {root / 'calibration.txt'}",
                  stacklevel=3)
    return np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]])


class ImageFolderSequence(StampedSequence):
    """A plain folder of images; images load lazily in `load_frame`."""

    def __init__(self, root, *, fps: float = 30.0, intrinsics: Intrinsics | None = None,
                 max_time_diff: float = 0.02):
        root = Path(root)
        if not root.is_dir():
            raise FileNotFoundError(f"{FMT}: {root} is not a folder")
        if not fps > 0:
            raise ValueError(f"{FMT}: fps must be positive, got {fps}")
        files = image_files(root)
        if not files:
            raise ValueError(f"{FMT}: no {'/'.join(EXTENSIONS)} images in {root} nor in its "
                             f"{' or '.join(s + '/' for s in SUBFOLDERS)}; pass the folder "
                             "that holds the frames")
        self.root, self.name = root, root.resolve().name
        self._files, self._t, self.stamp_source = _stamps(files, float(fps))
        self.fps = float(fps)

        self._poses = None
        if self.stamp_source == "file names" and (root / "groundtruth.txt").is_file():
            t_gt, T_gt = read_trajectory(root / "groundtruth.txt")
            i, j = associate(self._t, t_gt, max_time_diff)
            self._poses = np.full((len(self._t), 4, 4), np.nan)
            self._poses[i] = T_gt[j]

        first = read_image(self._files[0], FMT)
        size = (first.shape[1], first.shape[0])
        _check_sizes(self._files, size)
        dist = None
        if intrinsics is not None:
            if tuple(intrinsics.size) != size:
                raise ValueError(f"{FMT}: intrinsics are for {intrinsics.size}, the images in "
                                 f"{root} are {size}")
            K = intrinsics_numpy(intrinsics)
        elif (root / "calibration.txt").is_file():
            p, dist = read_calibration(root / "calibration.txt", FMT, "guessed intrinsics")
            K = np.array([[p[0], 0, p[2]], [0, p[1], p[3]], [0, 0, 1]])
        else:
            K = _guess_intrinsics(root, size)
        self._maps = None
        if (setup := undistort_maps(K, dist, size)) is not None:
            K, self._maps = setup
        self.intrinsics = Intrinsics.from_matrix(K, *size)
        self.distortion = None

    def load_frame(self, i: int) -> Frame:
        W, H = self.intrinsics.size
        path = self._files[i]
        rgb = read_image(path, FMT)
        if rgb.shape[:2] != (H, W):
            raise _size_error(path, (rgb.shape[1], rgb.shape[0]), self._files[0], (W, H))
        if self._maps is not None:
            rgb = remap(rgb, self._maps)
        T = None
        if self._poses is not None and np.all(np.isfinite(self._poses[i])):
            T = self._poses[i]
        return Frame(timestamp=float(self._t[i]), rgb=rgb, T_wc=T)


def read_images(root, *, fps: float = 30.0, intrinsics: Intrinsics | None = None,
                max_time_diff: float = 0.02) -> ImageFolderSequence:
    """Open a plain folder of images (see the module docstring for order, stamps, intrinsics).
    fps sets the stamps of frames whose names are not timestamps; ground truth is matched
    within max_time_diff s as the TUM reader matches it."""
    return ImageFolderSequence(root, fps=fps, intrinsics=intrinsics,
                               max_time_diff=max_time_diff)
