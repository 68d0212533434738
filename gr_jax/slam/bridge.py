"""A motion bridge across a loss: where a new map starts in the frame and scale of the lost one.

A fast pan can leave the map behind: tracking is lost, a new map is initialised some frames
later, and unless one of its keyframes relocalises in the old map (`Slam._try_align`) the two
stay in unrelated frames and scales (on the blurred pans of the fast kind the descriptors of
the two passes seldom match). The bridge dead-reckons the camera through the lost frames
instead: each frame's rotation from the dense flow between it and the frame before
(`flow_rotation`, the rotation that best maps the bearings of the checked flow's pixels onto
their flowed positions), its centre moved on by the lost map's last velocity (world frame,
the mean over its last tracked frames). When the new map initialises, its first keyframe is
put at the bridged pose of that frame, with the scale that gives the new map's median scene
depth in that keyframe the lost map's median depth in its last tracked frame ("depth": a room
seen from one place and the next is about as deep), or that makes the new map's initial
baseline the distance the bridge travelled between its two keyframes ("speed"). It is a
guess, kept as such: the map is marked aligned by "motion", and a relocalisation in the old
map later replaces it (`Slam._try_align`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np

from gr_jax.slam.initializer import rotation_from_rays, unit_rays

_STEP = 8  # flow sampled every _STEP pixels in each direction


def flow_rotation(flow: np.ndarray, ok: np.ndarray, K: np.ndarray,
                  image: np.ndarray | None = None, min_gradient: float = 4.0,
                  min_points: int = 30) -> np.ndarray | None:
    """R_21 [3, 3] (camera 1 -> 2) that best maps the bearings of pixels p of frame 1 onto
    those of p + flow(p) in frame 2 (Kabsch, refitted twice on the pixels within 3x the median
    angle), from the pixels where ok [H, W] and, given frame 1's image [H, W], its gradient
    is at least min_gradient (grey levels a pixel: a black or bare frame's zero flow would
    pass the forward-backward check and read as no rotation); None with fewer than min_points.
    Translation parallax is absorbed into the rotation: small against a fast pan's rotation."""
    H, W = ok.shape
    v, u = np.mgrid[_STEP // 2:H:_STEP, _STEP // 2:W:_STEP]
    keep = ok[v, u]
    if image is not None:
        img = np.asarray(image, np.float32)
        left, right = np.clip(u - 1, 0, W - 1), np.clip(u + 1, 0, W - 1)
        up, down = np.clip(v - 1, 0, H - 1), np.clip(v + 1, 0, H - 1)
        grad = np.hypot(img[v, right] - img[v, left], img[down, u] - img[up, u]) / 2
        keep &= grad >= min_gradient
    if keep.sum() < min_points:
        return None
    x1 = np.stack([u[keep], v[keep]], 1).astype(np.float64)
    x2 = x1 + flow[v[keep], u[keep]].astype(np.float64)
    b1, b2 = unit_rays(x1, K), unit_rays(x2, K)
    use = np.ones(len(b1), bool)
    for _ in range(2):  # fit, keep the pixels within 3x the median angle, fit again
        R = rotation_from_rays(b1[use], b2[use])
        err = np.arccos(np.clip(np.sum(b2 * (b1 @ R.T), 1), -1.0, 1.0))
        use = err <= max(3.0 * np.median(err[use]), 1e-4)
        if use.sum() < min_points:
            return None
    return rotation_from_rays(b1[use], b2[use])


@dataclasses.dataclass
class Bridge:
    """Dead-reckoned world poses (the lost map's frame) of the frames since the last tracked one.

    index: the map index the lost map's frames report; poses: frame index -> T_wc [4, 4];
    velocity [3]: world centre motion per frame; omega [3, 3]: the last tracked frame-to-frame
    rotation (camera k -> k+1), the rotation used where no flow rotation is found; depth: the
    median depth of the last tracked frame's points, in the lost map's units (bridge_scale
    "cnn": their median ratio of map depth to the depth network's, map units per metre)."""

    index: int
    poses: dict[int, np.ndarray]
    velocity: np.ndarray
    omega: np.ndarray
    depth: float
    # (frame index, z [n], uv [n, 2]): the last tracked frame's points depth was judged on
    seen: tuple | None = None

    def step(self, index: int, R_21: np.ndarray | None) -> None:
        """Pose frame `index` (the next one) from the last: rotation R_21 (last -> this camera;
        None: the last tracked one again), centre moved on by the velocity."""
        T = self.poses[max(self.poses)]
        R_cw = (self.omega if R_21 is None else R_21) @ T[:3, :3].T
        out = np.eye(4)
        out[:3, :3] = R_cw.T
        out[:3, 3] = T[:3, 3] + self.velocity
        self.poses[index] = out

    def sim3(self, first: int, second: int, T_first_second: np.ndarray, median_depth: float,
             how: str) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(scale, R, t) with X -> scale * R @ X + t taking a new map whose first keyframe
        (frame `first`) is the identity, whose second (frame `second`) is at T_first_second and
        whose median scene depth in the first is median_depth (how "cnn": the new map's units
        per network metre), into the bridge's frame; None if a pose is missing or the scale is
        not finite and positive."""
        if first not in self.poses or second not in self.poses:
            return None
        T = self.poses[first]
        if how in ("depth", "cnn"):  # cnn: depth and median_depth are map units per metre
            scale = self.depth / median_depth if median_depth > 0 else np.nan
        else:  # "speed"
            travelled = np.linalg.norm(self.poses[second][:3, 3] - T[:3, 3])
            base = np.linalg.norm(T_first_second[:3, 3])
            scale = travelled / base if base > 0 else np.nan
        if not np.isfinite(scale) or scale <= 0:
            return None
        return float(scale), T[:3, :3].copy(), T[:3, 3].copy()


def depth_at(uv: np.ndarray, depth: np.ndarray, size_wh: tuple[int, int]) -> np.ndarray:
    """[N] float64: depth [h, w] (any h, w) at the pixel holding each of the points uv [N, 2] of
    a size_wh camera (pixel centres at integers in both images)."""
    d = np.asarray(depth, np.float64)
    h, w = d.shape
    u = np.clip(np.floor((uv[:, 0] + 0.5) * (w / size_wh[0])), 0, w - 1).astype(np.int64)
    v = np.clip(np.floor((uv[:, 1] + 0.5) * (h / size_wh[1])), 0, h - 1).astype(np.int64)
    return d[v, u]


def depth_ratio(z: np.ndarray, uv: np.ndarray, depth: np.ndarray,
                size_wh: tuple[int, int]) -> float:
    """Median of z [N] (map depths of points seen at pixels uv [N, 2] of a size_wh camera) over
    depth [h, w] (metres, any h, w) at the pixel holding each point (`depth_at`): the map's
    units per metre; nan with fewer than 10 points where both are positive and finite."""
    return median_ratio(z, depth_at(uv, depth, size_wh))


def median_ratio(z: np.ndarray, d: np.ndarray) -> float:
    """Median of z [N] over d [N] where both are positive (and d finite); nan with fewer than
    10 such points."""
    ok = (z > 0) & np.isfinite(d) & (d > 0)
    return float(np.median(z[ok] / d[ok])) if ok.sum() >= 10 else float("nan")


def as_rgb(image: np.ndarray) -> np.ndarray:
    """[H, W] / [H, W, 1] / [H, W, 3] uint8 or float in [0, 1] -> [H, W, 3] float32 in [0, 1]
    (grey repeated in the three channels)."""
    im = np.asarray(image)
    if im.ndim == 3 and im.shape[2] == 1:
        im = im[..., 0]
    im = im.astype(np.float32) / 255.0 if im.dtype == np.uint8 else \
        np.clip(np.nan_to_num(im.astype(np.float32), nan=0.0), 0.0, 1.0)
    return np.repeat(im[..., None], 3, -1) if im.ndim == 2 else im


def network_depth(model: str) -> Callable[[np.ndarray], np.ndarray]:
    """image [H, W, 3] float RGB in [0, 1] -> [H, W] metres from the shipped depth network (or
    checkpoint path) `model`: loaded at the first call, once per process (a first call also
    compiles it for the image size, some seconds). A model that is not there fails here, at
    once, not at the first loss (FileNotFoundError)."""
    from gr_jax.models.depth_model import resolve
    resolve(model)

    def predict(image: np.ndarray) -> np.ndarray:
        return np.asarray(_depth_model(model).predict(image[None])[0])

    return predict


@functools.lru_cache(maxsize=4)
def _depth_model(model: str):
    from gr_jax.models import DepthModel  # the SLAM imports no network until it needs one
    return DepthModel.load(model)
