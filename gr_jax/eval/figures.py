"""Pictures of results: one depth colouring (near = red) with a labelled colour bar, the
RGB | GT | pretrained | refined depth sheet, and a top view of trajectories.

Drawn with OpenCV into RGB uint8 arrays; `save_png` writes them.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

NO_DATA_GREY = 64


def colour_depth(depth: np.ndarray, d_max: float, d_min: float = 0.0) -> np.ndarray:
    """[H, W] metres -> [H, W, 3] RGB uint8, turbo map with near = red, far = blue; invalid
    (0 or non-finite) = black. The one depth colouring of the project."""
    depth = np.asarray(depth, np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    x = np.clip((np.where(valid, depth, d_max) - d_min) / max(d_max - d_min, 1e-9), 0, 1)
    bgr = cv2.applyColorMap(np.uint8(np.round(255 * (1 - x))), cv2.COLORMAP_TURBO)
    return np.where(valid[..., None], bgr[..., ::-1], 0).astype(np.uint8)


def put_label(img: np.ndarray, text: str, org: tuple[int, int] | None = None,
              scale: float | None = None) -> np.ndarray:
    """Copy of img with white text outlined in black (readable on any colour)."""
    out = np.ascontiguousarray(img.copy())
    scale = scale or max(img.shape[1] / 640, 0.35)
    org = org or (4, int(16 * scale) + 4)
    for colour, width in (((0, 0, 0), 3), ((255, 255, 255), 1)):
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, width, cv2.LINE_AA)
    return out


def colour_bar(height: int, d_max: float, d_min: float = 0.0, width: int = 56,
               ticks: int = 5) -> np.ndarray:
    """Vertical colour bar [height, width, 3] (near at the top) with tick labels in metres."""
    height = max(int(height), 40)
    bar_w = 14
    ramp = np.linspace(d_min, d_max, height)[:, None].repeat(bar_w, 1)
    ramp[ramp <= 0] = 1e-6
    out = np.full((height, width, 3), 255, np.uint8)
    out[:, :bar_w] = colour_depth(ramp, d_max, d_min)
    scale = 0.35
    for k in range(ticks):
        v = d_min + (d_max - d_min) * k / (ticks - 1)
        y = int(round(k / (ticks - 1) * (height - 1)))
        out[max(y - 1, 0):y + 1, bar_w:bar_w + 4] = 0
        ty = int(np.clip(y + 4, 10, height - 2))
        cv2.putText(out, f"{v:.1f} m", (bar_w + 5, ty), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (0, 0, 0), 1, cv2.LINE_AA)
    return out


def _panel(depth: np.ndarray | None, shape: tuple[int, int], d_max: float, title: str):
    if depth is None:
        img = np.full((*shape, 3), NO_DATA_GREY, np.uint8)
        return put_label(put_label(img, title), "not available",
                         (4, shape[0] // 2), 0.4)
    return put_label(colour_depth(depth, d_max), title)


def depth_sheet(rgbs: list[np.ndarray], gts: list[np.ndarray | None],
                pretrained: list[np.ndarray], refined: list[np.ndarray]) -> np.ndarray:
    """Rows of RGB | GT depth | pretrained | refined (+ one colour bar), RGB uint8.

    rgbs float [H, W, 3] in [0, 1]; depths [H, W] metres; a GT of None draws a grey panel.
    The colour range is shared by all panels: the 99th percentile of the predictions, x1.2.
    """
    if not rgbs:
        raise ValueError("depth_sheet: no frames to draw")
    stack = np.stack(pretrained + refined).astype(np.float64)
    finite = stack[np.isfinite(stack) & (stack > 0)]
    d_max = float(np.percentile(finite, 99)) * 1.2 if finite.size else 1.0
    rows = []
    for rgb, gt, p, r in zip(rgbs, gts, pretrained, refined, strict=True):
        shape = rgb.shape[:2]
        u8 = np.uint8(np.clip(np.rint(np.nan_to_num(np.asarray(rgb)) * 255), 0, 255))
        rows.append(np.hstack([put_label(u8, "RGB"), _panel(gt, shape, d_max, "GT depth"),
                               _panel(p, shape, d_max, "pretrained"),
                               _panel(r, shape, d_max, "refined")]))
    sheet = np.vstack(rows)
    return np.hstack([sheet, colour_bar(sheet.shape[0], d_max)])


def trajectory_top_view(est: np.ndarray, gt: np.ndarray | None = None, size: int = 480,
                        lost: np.ndarray | None = None) -> np.ndarray:
    """Top view of positions est [N, 3] (blue, NaN = lost) and gt [M, 3] (grey), RGB uint8
    [size, size, 3] with a metre scale bar. The view plane is spanned by the two main axes of
    the positions (PCA), so it is a top view whichever world axis points up; `lost` [N] bool
    marks lost frames in red at the last known position."""
    est = np.asarray(est, np.float64).reshape(-1, 3)
    sets = [est] + ([np.asarray(gt, np.float64).reshape(-1, 3)] if gt is not None else [])
    allp = np.concatenate([q[np.isfinite(q).all(1)] for q in sets])
    img = np.full((size, size, 3), 255, np.uint8)
    if len(allp) < 2:
        return put_label(img, "no poses", scale=0.5)
    centre = allp.mean(0)
    _, _, vt = np.linalg.svd(allp - centre, full_matrices=False)
    axes = vt[:2].T
    flat = (allp - centre) @ axes
    span = float(max(np.ptp(flat, 0).max(), 1e-6))
    lo = flat.min(0) - (span - np.ptp(flat, 0)) / 2  # centre the shorter axis
    margin = 0.08 * size

    def px(p):
        q = ((p - centre) @ axes - lo) / span * (size - 2 * margin) + margin
        return np.stack([q[:, 0], size - q[:, 1]], -1).round().astype(np.int32)

    def polyline(p, colour):
        ok = np.isfinite(p).all(1)
        q = px(np.where(ok[:, None], p, centre))
        for k in range(1, len(p)):
            if ok[k] and ok[k - 1]:
                cv2.line(img, tuple(map(int, q[k - 1])), tuple(map(int, q[k])), colour, 2,
                         cv2.LINE_AA)

    if gt is not None:
        polyline(sets[1], (150, 150, 150))
    polyline(est, (30, 90, 220))
    if lost is not None and np.any(lost):
        known = np.nonzero(np.isfinite(est).all(1))[0]
        for k in np.nonzero(lost)[0]:
            before = known[known <= k]
            if len(before):
                c = px(est[before[-1]][None])[0]
                cv2.circle(img, (int(c[0]), int(c[1])), 4, (220, 40, 40), -1)
    metres = 10 ** np.floor(np.log10(span / 2))
    bar = int(metres / span * (size - 2 * margin))
    y = size - 12
    cv2.line(img, (10, y), (10 + bar, y), (0, 0, 0), 2)
    cv2.putText(img, f"{metres:g} m", (10, y - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                cv2.LINE_AA)
    legend = "estimate (blue)" + ("  ground truth (grey)" if gt is not None else "")
    legend += "  lost (red)" if lost is not None and np.any(lost) else ""
    cv2.putText(img, legend, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an RGB uint8 picture as PNG; ValueError if OpenCV cannot."""
    path = Path(path)
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise ValueError(f"cannot write picture {path}")
    return path
