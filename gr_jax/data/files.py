"""Files on disk, shared by the TUM / EuRoC / ScanNet / image-folder readers, the writers and
the run outputs.

Text tables, calibration.txt, TUM `associate.py` matching, YAML with OpenCV headers, image and
16-bit depth PNG I/O, undistortion maps. Every failure raises one ValueError or
FileNotFoundError that names the format and the file. (Pose conversions live in
`gr_jax.geometry.poses_np`.)
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml


def require_file(root: Path, rel: str, fmt: str) -> Path:
    """root/rel, or FileNotFoundError naming it."""
    path = Path(root) / rel
    if not path.is_file():
        raise FileNotFoundError(f"{fmt}: {rel} not found in {root}")
    return path


def read_lines(path: Path, fmt: str) -> list[tuple[int, str]]:
    """(line number, stripped text) of the non-empty, non-`#` lines of a text file."""
    try:
        # utf-8-sig: a byte-order mark (as some editors write) is not part of the first line
        text = Path(path).read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{fmt}: cannot read {path}: {e}") from None
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s and not s.startswith("#"):
            out.append((n, s))
    return out


def read_stamped_table(path: Path, fmt: str, ncols: int, what: str
                       ) -> tuple[np.ndarray, list[list[str]]]:
    """TUM-style `timestamp field...` file -> (stamps [N] sorted, fields per stamp).

    Fields split on spaces, tabs or commas as `associate.py` reads them; lines in any order
    are sorted by stamp, as there. A repeated timestamp is an error unless the lines agree (two
    images or poses at one instant: which one is meant cannot be told). `ncols` counts the
    timestamp.
    """
    rows: dict[float, list[str]] = {}
    line_of: dict[float, int] = {}
    for n, s in read_lines(path, fmt):
        parts = s.replace(",", " ").replace("\t", " ").split()
        if what.endswith("filename") and len(parts) > ncols:
            raise ValueError(f"{fmt}: {path} line {n}: expected '{what}', got {len(parts)} "
                             f"fields in {s[:80]!r} (a file name with a space? rename it)")
        try:
            if len(parts) < ncols:
                raise ValueError
            t = float(parts[0])
            if not np.isfinite(t):
                raise ValueError
        except ValueError:
            raise ValueError(f"{fmt}: {path} line {n}: expected '{what}', got {s[:80]!r} "
                             "(a truncated or hand-edited file?)") from None
        if t in rows and rows[t] != parts[1:ncols]:
            raise ValueError(f"{fmt}: {path} line {n} repeats timestamp {parts[0]} of line "
                             f"{line_of[t]} with other values; keep one of the two lines")
        rows[t], line_of[t] = parts[1:ncols], n
    stamps = np.array(sorted(rows), np.float64)
    return stamps, [rows[t] for t in stamps]


def parse_floats(fields: list[list[str]], path: Path, fmt: str) -> np.ndarray:
    """[N][K] strings -> [N, K] float64, or ValueError naming the file."""
    try:
        return np.array(fields, np.float64).reshape(len(fields), -1)
    except ValueError:
        bad = next((r for r in fields if not _all_floats(r)), fields[0] if fields else [])
        raise ValueError(f"{fmt}: {path} has a non-numeric entry in the row "
                         f"{' '.join(bad)[:80]!r}; fix or delete that line") from None


def _all_floats(row: list[str]) -> bool:
    try:
        [float(v) for v in row]
    except ValueError:
        return False
    return True


def read_ns_csv(path: Path, fmt: str, ncols: int) -> tuple[np.ndarray, list[list[str]]]:
    """EuRoC csv (`#` header, `ns,field...`) -> (int64 ns [N] as written, fields [N][ncols-1])."""
    ns, fields = [], []
    for n, s in read_lines(path, fmt):
        parts = [p.strip() for p in s.split(",")]
        try:
            if len(parts) < ncols:
                raise ValueError
            ns.append(int(parts[0]))
        except ValueError:
            raise ValueError(f"{fmt}: {path} line {n}: expected {ncols} comma-separated "
                             f"fields starting with an integer ns timestamp, got {s[:80]!r}"
                             ) from None
        fields.append(parts[1:ncols])
    return np.array(ns, np.int64), fields


def read_calibration(path: Path, fmt: str, fallback: str) -> tuple[np.ndarray, np.ndarray | None]:
    """calibration.txt, one line `fx fy cx cy [k1 k2 p1 p2 [k3]]` -> (fx fy cx cy [4],
    radtan coefficients or None); `fallback` names what a reader uses without the file."""
    lines = read_lines(path, fmt)
    try:
        vals = np.array(lines[0][1].replace(",", " ").split(), np.float64) if lines else None
    except ValueError:
        vals = None
    if vals is None or len(vals) not in (4, 8, 9) or not np.all(np.isfinite(vals)):
        got = repr(lines[0][1][:60]) if lines else "nothing"
        raise ValueError(f"{fmt}: {path} must hold one line 'fx fy cx cy [k1 k2 p1 p2 [k3]]' "
                         f"(4, 8 or 9 numbers), got {got}; fix it, or delete it to fall back "
                         f"to {fallback}")
    return vals[:4], (vals[4:] if len(vals) > 4 else None)


def associate(first: np.ndarray, second: np.ndarray, max_difference: float,
              offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """TUM `associate.py`: greedy unique matching -> index pairs (i, j) sorted by first[i].

    Candidates are pairs with |a - (b + offset)| < max_difference, taken in order of (|dt|, a, b),
    each stamp at most once. first [N], second [M] unique float64 stamps.
    """
    a = np.asarray(first, np.float64)
    b_raw = np.asarray(second, np.float64)
    b = b_raw + offset
    order = np.argsort(b, kind="stable")
    bs = b[order]
    slack = 1e-9 * max(1.0, float(np.max(np.abs(a), initial=0.0)))
    lo = np.searchsorted(bs, a - max_difference - slack, "left")
    hi = np.searchsorted(bs, a + max_difference + slack, "right")
    counts = hi - lo
    ii = np.repeat(np.arange(len(a)), counts)
    starts = np.repeat(lo - (np.cumsum(counts) - counts), counts)
    jj = order[np.arange(int(counts.sum())) + starts]
    diff = np.abs(a[ii] - b[jj])
    keep = diff < max_difference
    ii, jj, diff = ii[keep], jj[keep], diff[keep]
    used_a = np.zeros(len(a), bool)
    used_b = np.zeros(len(b), bool)
    pairs = []
    for k in np.lexsort((b_raw[jj], a[ii], diff)):
        i, j = ii[k], jj[k]
        if not (used_a[i] or used_b[j]):
            used_a[i] = used_b[j] = True
            pairs.append((i, j))
    pairs.sort(key=lambda p: a[p[0]])
    idx = np.array(pairs, np.int64).reshape(-1, 2)
    return idx[:, 0], idx[:, 1]






class _YamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads OpenCV's `!!opencv-matrix` mappings."""


_YamlLoader.add_constructor(
    "tag:yaml.org,2002:opencv-matrix", lambda loader, node: loader.construct_mapping(node))


def load_yaml(path: Path, fmt: str) -> dict:
    """YAML dict; drops OpenCV's `%YAML:1.0` directive line, which PyYAML rejects."""
    lines = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    text = "\n".join(line for line in lines if not line.lstrip().startswith("%YAML"))
    try:
        data = yaml.load(text, Loader=_YamlLoader)
    except yaml.YAMLError as e:
        mark, problem = getattr(e, "problem_mark", None), getattr(e, "problem", None)
        where = (f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
                 if mark is not None and problem else " ".join(str(e).split()))
        raise ValueError(f"{fmt}: {path} is not valid YAML ({where})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{fmt}: {path} does not hold a YAML mapping")
    return data


def yaml_array(data: dict, key: str, shape: tuple[int, ...], path: Path, fmt: str) -> np.ndarray:
    """data[key] (a list, nested lists, or a {rows, cols, data} mapping) as float64 `shape`."""
    if key not in data:
        raise ValueError(f"{fmt}: {path} has no '{key}'")
    v = data[key]
    if isinstance(v, dict):
        v = v.get("data")
    try:
        arr = np.array(v, np.float64).reshape(shape)
    except (TypeError, ValueError):
        raise ValueError(f"{fmt}: {path}: '{key}' is not {int(np.prod(shape))} numbers"
                         ) from None
    return arr


def read_image(path: Path, fmt: str) -> np.ndarray:
    """Image file -> float32 [H, W, 3] RGB in [0, 1] (grayscale replicated, alpha dropped)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{fmt}: cannot read image {path} (missing or corrupt)")
    scale = 65535.0 if img.dtype == np.uint16 else 255.0 if img.dtype == np.uint8 else 1.0
    if img.ndim == 2 or img.shape[2] == 1:
        img = np.repeat(img.reshape(img.shape[0], img.shape[1], 1), 3, axis=2)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img.astype(np.float32) / np.float32(scale)


def read_depth(path: Path, fmt: str, scale: float) -> np.ndarray:
    """16-bit depth PNG -> float32 [H, W] metres (value / scale; 0 stays 0 = invalid)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{fmt}: cannot read depth image {path} (missing or corrupt)")
    if img.ndim != 2 or img.dtype != np.uint16:
        raise ValueError(f"{fmt}: depth image {path} must be single-channel 16-bit, got "
                         f"{img.dtype} {img.shape}")
    return img.astype(np.float32) / np.float32(scale)


def _imwrite(path: Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img):
        raise ValueError(f"cannot write image {path}")


def write_image(path: Path, rgb: np.ndarray, gray: bool = False) -> None:
    """Float RGB [H, W, 3] in [0, 1] -> 8-bit PNG (colour, or BT.601 grayscale when gray)."""
    u8 = np.clip(np.round(np.nan_to_num(np.asarray(rgb, np.float32)) * 255.0), 0, 255)
    u8 = u8.astype(np.uint8)
    if u8.ndim == 2:
        out = u8
    elif gray:
        out = cv2.cvtColor(u8, cv2.COLOR_RGB2GRAY)
    else:
        out = cv2.cvtColor(u8, cv2.COLOR_RGB2BGR)
    _imwrite(path, out)


def write_depth(path: Path, depth: np.ndarray, scale: float) -> None:
    """Metric depth [H, W] -> 16-bit PNG of round(depth * scale); invalid and out-of-range -> 0."""
    d = np.asarray(depth, np.float64)
    q = np.round(np.where(np.isfinite(d) & (d > 0), d, 0.0) * scale)
    q[q > 65535] = 0
    _imwrite(path, q.astype(np.uint16))


def undistort_maps(K: np.ndarray, dist: np.ndarray | None, size: tuple[int, int]
                   ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None:
    """(new K, remap maps) undistorting radtan `dist` at size (W, H), or None if no distortion.

    The new K comes from `cv2.getOptimalNewCameraMatrix` with alpha=0 at the same size: every
    output pixel sees the scene (no black border), at the cost of a slight crop.
    """
    if dist is None or not np.any(dist):
        return None
    K = np.asarray(K, np.float64)
    dist = np.asarray(dist, np.float64)
    new_K, _ = cv2.getOptimalNewCameraMatrix(K, dist, size, 0.0, size)
    maps = cv2.initUndistortRectifyMap(K, dist, None, new_K, size, cv2.CV_32FC1)
    return new_K, maps


def remap(img: np.ndarray, maps: tuple[np.ndarray, np.ndarray], nearest: bool = False
          ) -> np.ndarray:
    """Apply undistortion maps (bilinear for images, nearest for depth)."""
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.remap(img, maps[0], maps[1], interp, borderMode=cv2.BORDER_CONSTANT)
