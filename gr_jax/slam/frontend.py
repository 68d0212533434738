"""Front-end: grayscale input, ORB over a pyramid spread over a grid, flow-guided association.

Association (paper Sec. 3.1, RAFT-SLAM's idea with DIS flow): a feature p of frame i-1 tied to
a map point is looked up at p + F(p) in frame i; the keypoint within `flow_radius` (pixels of
the feature's pyramid level) with the smallest descriptor distance is taken, else a new feature
is made there with the descriptor carried over.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from gr_jax.flow.base import sample_flow
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.matching import candidate_pairs, hamming_pairs


@dataclasses.dataclass
class Features:
    """N keypoints of one image: uv [N, 2] float32 px, octave [N] int32, desc [N, 32] uint8."""

    uv: np.ndarray
    octave: np.ndarray
    desc: np.ndarray

    def __len__(self) -> int:
        return len(self.uv)

    def append(self, uv: np.ndarray, octave: np.ndarray, desc: np.ndarray) -> np.ndarray:
        """Add features in place; returns their indices."""
        n = len(self.uv)
        self.uv = np.concatenate([self.uv, np.asarray(uv, np.float32).reshape(-1, 2)])
        self.octave = np.concatenate([self.octave, np.asarray(octave, np.int32)])
        self.desc = np.concatenate([self.desc, np.asarray(desc, np.uint8).reshape(-1, 32)])
        return np.arange(n, len(self.uv))


def to_uint8(image: np.ndarray) -> np.ndarray:
    """uint8 as given, or float in [0, 1] rounded to uint8 (NaN as 0); ValueError otherwise."""
    im = np.asarray(image)
    if im.dtype == np.uint8:
        return im
    if not np.issubdtype(im.dtype, np.floating):
        raise ValueError(f"image: expected uint8 or float in [0, 1], got {im.dtype}")
    return np.clip(np.nan_to_num(im, nan=0.0) * 255.0 + 0.5, 0, 255).astype(np.uint8)


def to_gray(image: np.ndarray, size_wh: tuple[int, int] | None = None) -> np.ndarray:
    """[H, W] or [H, W, 3] uint8 (RGB) or float in [0, 1] -> [H, W] uint8; ValueError otherwise."""
    im = np.asarray(image)
    if im.ndim == 3 and im.shape[2] == 1:
        im = im[..., 0]
    if im.ndim not in (2, 3) or (im.ndim == 3 and im.shape[2] != 3):
        raise ValueError(f"image: expected [H, W] or [H, W, 3], got shape {im.shape}")
    if size_wh is not None and (im.shape[1], im.shape[0]) != tuple(size_wh):
        raise ValueError(f"image: expected {size_wh[0]}x{size_wh[1]}, got {im.shape[1]}x"
                         f"{im.shape[0]}")
    im = to_uint8(im)
    if im.ndim == 3:
        im = cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(im)


def empty_features() -> Features:
    return Features(np.zeros((0, 2), np.float32), np.zeros(0, np.int32),
                    np.zeros((0, 32), np.uint8))


def _grid_select(uv: np.ndarray, response: np.ndarray, n: int, cell: int, shape) -> np.ndarray:
    """Indices of at most n keypoints spread over a grid: the strongest of each cell first."""
    H, W = shape
    cols = max(1, int(np.ceil(W / cell)))
    cell_id = (uv[:, 1] // cell).astype(int) * cols + (uv[:, 0] // cell).astype(int)
    order = np.lexsort((-response, cell_id))
    cid = cell_id[order]
    rank = np.arange(len(order)) - np.searchsorted(cid, cid)  # rank inside its cell
    # round-robin over cells: every cell's best, then every cell's second best, ...
    pick = order[np.lexsort((-response[order], rank))]
    return np.sort(pick[:n])


class OrbExtractor:
    """ORB keypoints and descriptors over a scale pyramid, distributed over a grid."""

    def __init__(self, cfg: SlamConfig):
        self.cfg = cfg
        self._orb = cv2.ORB_create(nfeatures=3 * cfg.n_features, scaleFactor=cfg.scale_factor,
                                   nlevels=cfg.n_levels, edgeThreshold=19, patchSize=31,
                                   fastThreshold=cfg.fast_threshold)

    def __call__(self, gray: np.ndarray) -> Features:
        kps, desc = self._orb.detectAndCompute(gray, None)
        if not kps or desc is None:
            return empty_features()
        uv = np.array([k.pt for k in kps], np.float32)
        # ORB's pt is in level-0 pixel units with the centre of pixel (0, 0) at (0, 0).
        octave = np.array([k.octave for k in kps], np.int32)
        response = np.array([k.response for k in kps], np.float32)
        keep = _grid_select(uv, response, self.cfg.n_features, self.cfg.grid_cell, gray.shape)
        return Features(uv[keep], octave[keep], desc[keep])


def patch_zncc(prev: np.ndarray, cur: np.ndarray, uv_prev: np.ndarray, uv_cur: np.ndarray,
               half: int = 4, min_std: float = 2.0) -> np.ndarray:
    """[N] zero-mean normalised cross-correlation of (2 half + 1)^2 patches of two [H, W] uint8
    images around uv_prev / uv_cur [N, 2] (rounded); -1 where either patch is flat."""
    N = len(uv_prev)
    if N == 0:
        return np.zeros(0)
    o = np.arange(-half, half + 1)

    def patches(img, uv):
        H, W = img.shape
        c = np.rint(uv).astype(int)
        ys = np.clip(c[:, 1, None, None] + o[None, :, None], 0, H - 1)
        xs = np.clip(c[:, 0, None, None] + o[None, None, :], 0, W - 1)
        p = img[ys, xs].reshape(N, -1).astype(np.float32)
        return p - p.mean(1, keepdims=True)

    a, b = patches(prev, uv_prev), patches(cur, uv_cur)
    sa, sb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    flat = (sa < min_std * np.sqrt(a.shape[1])) | (sb < min_std * np.sqrt(a.shape[1]))
    return np.where(flat, -1.0, np.sum(a * b, 1) / np.maximum(sa * sb, 1e-6))


@dataclasses.dataclass
class FlowAssociation:
    """Per source feature: cur [S] index into the current features (-1: none), distance [S]
    Hamming distance of that match (-1 for carried features), carried [S] bool (a new feature
    made at p + F(p) with the source descriptor), valid [S] (reliable flow)."""

    cur: np.ndarray
    distance: np.ndarray
    carried: np.ndarray
    valid: np.ndarray


def flow_associate(src_uv: np.ndarray, src_desc: np.ndarray, src_octave: np.ndarray,
                   flow: np.ndarray, reliable: np.ndarray, cur: Features,
                   cfg: SlamConfig, carry: bool = True,
                   images: tuple[np.ndarray, np.ndarray] | None = None) -> FlowAssociation:
    """Tie source features [S] to `cur` through flow [H, W, 2]; appends carried features to cur.

    A keypoint of cur is taken by at most one source feature (the one nearest in descriptor);
    the others become carried features when `carry`, else stay unmatched. With images
    (prev, cur gray), a carried feature also needs its patch to correlate (ZNCC >=
    cfg.carry_min_zncc) with the source's: flow is smooth everywhere, even over a black frame.
    """
    S = len(src_uv)
    H, W = flow.shape[:2]
    target = src_uv + sample_flow(flow, src_uv)
    ri = np.clip(np.rint(src_uv).astype(int), 0, [W - 1, H - 1])
    valid = reliable[ri[:, 1], ri[:, 0]] & (target[:, 0] >= 0) & (target[:, 0] <= W - 1) \
        & (target[:, 1] >= 0) & (target[:, 1] <= H - 1)
    idx = np.full(S, -1, np.int64)
    dist = np.full(S, -1, np.int64)
    if S and len(cur):
        # the radius is 1 px at the source feature's pyramid level, and the keypoint must come
        # from a neighbouring level (ORB-SLAM's scale check): FAST positions are whole pixels
        # of their level, and a blob seen at two levels must not steal the other's match
        radius = cfg.flow_radius * cfg.scale_factor ** src_octave.astype(np.float64)
        live = np.flatnonzero(valid)
        si, ci = candidate_pairs(target[live], radius[live], cur.uv)
        si = live[si]
        near = np.abs(src_octave[si] - cur.octave[ci]) <= 1
        si, ci = si[near], ci[near]
        if si.size:
            hd = hamming_pairs(src_desc[si], cur.desc[ci])
            ok = hd <= cfg.match_threshold
            si, ci, hd = si[ok], ci[ok], hd[ok]
            order = np.argsort(hd, kind="stable")
            taken_s, taken_c = np.zeros(S, bool), np.zeros(len(cur), bool)
            for s, c, h in zip(si[order].tolist(), ci[order].tolist(), hd[order].tolist(),
                               strict=True):
                if not taken_s[s] and not taken_c[c]:
                    taken_s[s], taken_c[c] = True, True
                    idx[s], dist[s] = c, h
    carried = valid & (idx < 0) & carry
    if images is not None and carried.any():
        c = np.flatnonzero(carried)
        carried[c] = patch_zncc(images[0], images[1], src_uv[c], target[c]) >= cfg.carry_min_zncc
    if carried.any():
        idx[carried] = cur.append(target[carried], src_octave[carried], src_desc[carried])
    return FlowAssociation(idx, dist, carried, valid)
