"""ScanNet scene exported by ScanNet's SensReader: reader.

Layout:
  color/<i>.jpg                  colour, 1296x968 in ScanNet
  depth/<i>.png                  uint16 millimetres, 640x480, 0 = invalid
  pose/<i>.txt                   4x4 camera-to-world T_wc; a matrix with -inf (ScanNet's mark
                                 of a failed pose) becomes a NaN row of `gt_poses` and
                                 `Frame.T_wc = None`
  intrinsic/intrinsic_color.txt  4x4, top-left 3x3 is K of the colour camera
  intrinsic/intrinsic_depth.txt  4x4, K of the depth camera (when absent: the colour K rescaled)

Frames are delivered on the depth camera's pixel grid, with the depth intrinsics: colour is
resized to the depth size (INTER_AREA, intrinsics by `camera.rescale`) and then resampled by the
affine map between that rescaled colour K and the depth K, since the two differ beyond a scale
(same optical centre, so each colour pixel lands on its depth pixel). Without depth/ the colour
images are delivered as they are. The export has no timestamps: frame index / fps (30 Hz).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gr_jax.data.files import read_depth, read_image, require_file
from gr_jax.data.sequence import Frame, StampedSequence
from gr_jax.geometry.camera import Intrinsics, intrinsics_numpy, rescale
from gr_jax.geometry.poses_np import INVALID_POSE

FMT = "ScanNet"
DEPTH_SCALE = 1000.0
IMAGE_EXT = (".jpg", ".jpeg", ".png")


def _read_matrix(path: Path, shape=(4, 4)) -> np.ndarray:
    try:
        vals = np.array(path.read_text().split(), np.float64)
    except (OSError, UnicodeDecodeError, ValueError):
        vals = np.zeros(0)
    if vals.size != int(np.prod(shape)):
        raise ValueError(f"{FMT}: {path} is not a {shape[0]}x{shape[1]} matrix")
    return vals.reshape(shape)


def _frame_ids(color_dir: Path) -> tuple[np.ndarray, list[Path]]:
    files = [f for f in color_dir.iterdir() if f.suffix.lower() in IMAGE_EXT]
    try:
        ids = [int(f.stem) for f in files]
    except ValueError:
        bad = next(f for f in files if not f.stem.lstrip("-").isdigit())
        raise ValueError(f"{FMT}: colour image {bad} is not named <frame index>"
                         f"{bad.suffix}") from None
    order = np.argsort(ids)
    return np.array(ids, np.int64)[order], [files[k] for k in order]


class ScanNetSequence(StampedSequence):
    """An exported ScanNet scene; images load lazily in `load_frame`."""

    def __init__(self, root, *, fps: float = 30.0):
        root = Path(root)
        if not (root / "color").is_dir():
            raise FileNotFoundError(f"{FMT}: color/ not found in {root}")
        self.root, self.name = root, root.name
        ids, self._color = _frame_ids(root / "color")
        if not len(ids):
            raise ValueError(f"{FMT}: color/ in {root} holds no images")
        self.frame_ids = ids
        self._t = ids.astype(np.float64) / float(fps)

        self._depth = None
        if (root / "depth").is_dir():
            self._depth = [root / "depth" / f"{i}.png" for i in ids]
            for f in self._depth:
                if not f.is_file():
                    raise FileNotFoundError(f"{FMT}: depth/{f.name} not found in {root}")
        self._poses = None
        if (root / "pose").is_dir():
            poses = []
            for i in ids:
                T = _read_matrix(require_file(root, f"pose/{i}.txt", FMT))
                poses.append(T if np.all(np.isfinite(T)) else INVALID_POSE)
            self._poses = np.stack(poses)

        K_c = _read_matrix(require_file(root, "intrinsic/intrinsic_color.txt", FMT))[:3, :3]
        first = read_image(self._color[0], FMT)
        self._color_size = (first.shape[1], first.shape[0])
        intr_c = Intrinsics.from_matrix(K_c, *self._color_size)
        self._affine = None
        if self._depth is None:
            self.intrinsics = intr_c
            return
        d0 = read_depth(self._depth[0], FMT, DEPTH_SCALE)
        size = (d0.shape[1], d0.shape[0])
        intr_cs = rescale(intr_c, size)
        depth_K = root / "intrinsic" / "intrinsic_depth.txt"
        K_d = _read_matrix(depth_K)[:3, :3] if depth_K.is_file() else intrinsics_numpy(intr_cs)
        self.intrinsics = Intrinsics.from_matrix(K_d, *size)
        K_cs = intrinsics_numpy(intr_cs)
        sx, sy = K_cs[0, 0] / K_d[0, 0], K_cs[1, 1] / K_d[1, 1]
        A = np.array([[sx, 0.0, K_cs[0, 2] - sx * K_d[0, 2]],
                      [0.0, sy, K_cs[1, 2] - sy * K_d[1, 2]]])
        if not np.allclose(A, [[1, 0, 0], [0, 1, 0]], atol=1e-4):
            self._affine = A


    def load_frame(self, i: int) -> Frame:
        rgb = read_image(self._color[i], FMT)
        if (rgb.shape[1], rgb.shape[0]) != self._color_size:
            raise ValueError(f"{FMT}: {self._color[i]} is {rgb.shape[1]}x{rgb.shape[0]}, "
                             f"expected {self._color_size[0]}x{self._color_size[1]}")
        depth = None
        if self._depth is not None:
            W, H = self.intrinsics.size
            depth = read_depth(self._depth[i], FMT, DEPTH_SCALE)
            if depth.shape != (H, W):
                raise ValueError(f"{FMT}: {self._depth[i]} is {depth.shape[1]}x"
                                 f"{depth.shape[0]}, expected {W}x{H}")
            if self._color_size != (W, H):
                rgb = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_AREA)
            if self._affine is not None:
                rgb = cv2.warpAffine(rgb, self._affine, (W, H),
                                     flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                     borderMode=cv2.BORDER_REPLICATE)
        T = None
        if self._poses is not None and np.all(np.isfinite(self._poses[i])):
            T = self._poses[i]
        return Frame(timestamp=float(self._t[i]), rgb=rgb, depth=depth, T_wc=T)


def read_scannet(root, *, fps: float = 30.0) -> ScanNetSequence:
    """Open an exported ScanNet scene (see the module docstring)."""
    return ScanNetSequence(root, fps=fps)
