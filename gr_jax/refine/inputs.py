"""What refinement is fed per frame: image, pose, map points; from SLAM, ground truth or files.

`RefineFrame` is the one input type. Producers:
- `oracle_frames`: ground-truth poses and sparse ground-truth depth with noise (the stand-in for
  filtered SLAM map points), for testing refinement before / without SLAM;
- `trajectory_frames`: an external TUM trajectory plus either what each frame observed (an
  observation file, exact) or world map points (.npy [M, 3], visibility judged from the points);
  frames with no pose are emitted as lost (`tracking_ok=False`), never dropped;
- gr_jax's SLAM emits them directly.

`scale_aligned` brings a monocular trajectory of arbitrary scale to the depth network's scale
(paper Eq. 1) before refinement sees it.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from gr_jax.config import OracleConfig
from gr_jax.data.sequence import Sequence
from gr_jax.data.tum import read_trajectory
from gr_jax.geometry.camera import Intrinsics, rescale
from gr_jax.geometry.image import resize


@dataclasses.dataclass
class RefineFrame:
    """One frame at network resolution: image [h, w, 3], T_wc [4, 4], padded map points
    (mp_uv [N, 2] pixels, mp_depth [N] metres in this camera, mp_mask [N])."""

    index: int
    timestamp: float
    image: np.ndarray
    T_wc: np.ndarray
    mp_uv: np.ndarray
    mp_depth: np.ndarray
    mp_mask: np.ndarray
    tracking_ok: bool = True


def pad_points(uv: np.ndarray, depth: np.ndarray, n: int, rng: np.random.Generator | None = None):
    """Keep at most n points (random subset) and pad to n: (uv [n, 2], depth [n], mask [n])."""
    if len(uv) > n:
        keep = (rng or np.random.default_rng(0)).choice(len(uv), n, replace=False)
        uv, depth = uv[keep], depth[keep]
    m = len(uv)
    out_uv = np.zeros((n, 2), np.float32)
    out_d = np.zeros(n, np.float32)
    out_uv[:m], out_d[:m] = uv, depth
    return out_uv, out_d, np.arange(n) < m


def depth_at_points(depth: np.ndarray, frame: RefineFrame) -> tuple[np.ndarray, np.ndarray]:
    """(depth [h, w] at each of the frame's map points, nearest pixel; the points' own depth),
    float64, over the points where both are finite and > 0."""
    h, w = depth.shape
    uv = np.round(frame.mp_uv[frame.mp_mask]).astype(np.int64)
    d = depth[np.clip(uv[:, 1], 0, h - 1), np.clip(uv[:, 0], 0, w - 1)].astype(np.float64)
    d_map = frame.mp_depth[frame.mp_mask].astype(np.float64)
    ok = np.isfinite(d) & (d > 0) & np.isfinite(d_map) & (d_map > 0)
    return d[ok], d_map[ok]


def scale_uv(uv: np.ndarray, src: Intrinsics, dst: Intrinsics) -> np.ndarray:
    """Pixel coordinates between resolutions (pixel-centre convention of camera.rescale)."""
    s = np.array([dst.width / src.width, dst.height / src.height])
    return (uv + 0.5) * s - 0.5


def network_image(rgb: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Resize one RGB frame to the network's (h, w), as `DepthModel.predict` does."""
    h, w = size_hw
    if rgb.shape[:2] == (h, w):
        return np.asarray(rgb, np.float32)
    return np.asarray(resize(jnp.asarray(rgb, jnp.float32)[None], (w, h))[0][0])


def has_gt_depth(seq: Sequence, look: int = 5) -> bool:
    """Whether one of seq's first `look` frames with a ground-truth pose (else frame 0) has
    ground-truth depth: readers that make depth from a scan (EuRoC) have none where the pose is
    missing, real ground truth often starts after the images, and a TUM rgb image without a
    depth match has none either."""
    poses = seq.gt_poses
    idx = [0]
    if poses is not None and len(poses):
        ok = np.flatnonzero(np.isfinite(np.asarray(poses)).all((1, 2)))
        idx = ok[:look].tolist() or [0]
    return any(seq[int(i)].depth is not None for i in idx)


def oracle_frames(seq: Sequence, size_hw: tuple[int, int], cfg: OracleConfig | None = None,
                  max_points: int = 512) -> Iterator[RefineFrame]:
    """Ground-truth poses + GT depth sampled at cfg.point_fraction of pixels with noise.

    A frame without a ground-truth pose or depth (outside the ground truth) is a lost frame
    (tracking_ok False, no points); a warning counts those without depth."""
    if seq.gt_poses is None:
        raise ValueError(f"{seq.name}: oracle mode needs ground-truth poses")
    if not has_gt_depth(seq):
        raise ValueError(f"{seq.name}: oracle mode needs ground-truth depth (none on its first "
                         "frames with a ground-truth pose)")
    cfg = cfg or OracleConfig()
    rng = np.random.default_rng(cfg.seed)
    net = rescale(seq.intrinsics, (size_hw[1], size_hw[0]))
    no_depth = 0
    for i in range(len(seq)):
        f = seq[i]
        if f.depth is None:  # e.g. a EuRoC frame outside its ground truth: as a lost frame
            no_depth += 1
            yield RefineFrame(i, f.timestamp, network_image(f.rgb, size_hw),
                              np.eye(4, dtype=np.float32),
                              *pad_points(np.zeros((0, 2)), np.zeros(0), max_points, rng),
                              tracking_ok=False)
            continue
        v, u = np.nonzero(np.isfinite(f.depth) & (f.depth > 0))
        n = int(round(cfg.point_fraction * f.depth.size))
        pick = rng.choice(len(u), min(n, len(u)), replace=False) if len(u) else np.zeros(0, int)
        d = f.depth[v[pick], u[pick]] * (1.0 + cfg.depth_noise * rng.standard_normal(len(pick)))
        uv = scale_uv(np.stack([u[pick], v[pick]], -1).astype(np.float64), seq.intrinsics, net)
        ok = f.T_wc is not None and bool(np.isfinite(f.T_wc).all())
        T = f.T_wc.astype(np.float32) if ok else np.eye(4, dtype=np.float32)
        yield RefineFrame(i, f.timestamp, network_image(f.rgb, size_hw), T,
                          *pad_points(uv, d, max_points, rng), tracking_ok=ok)
    if no_depth:
        warnings.warn(f"{seq.name}: {no_depth} of {len(seq)} frames have no ground-truth depth "
                      "(TUM: no depth.txt stamp near theirs; EuRoC: outside the ground truth) "
                      "and were taken as lost", stacklevel=2)


def read_observations(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observation file: one line `timestamp u v depth` per map point seen in a frame (pixels at
    the sequence's image resolution, depth in metres along z in that camera, in the
    trajectory's scale; `#` comments) -> (stamps [M], uv [M, 2], depth [M])."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"observations file {path} not found")
    rows = []
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            vals = []
        if len(vals) != 4 or not np.all(np.isfinite(vals)):
            raise ValueError(f"observations file {path} line {n}: expected 'timestamp u v depth' "
                             f"(4 finite numbers), got {line[:80]!r}")
        rows.append(vals)
    if not rows:
        raise ValueError(f"observations file {path}: holds no observations")
    a = np.asarray(rows, np.float64)
    return a[:, 0], a[:, 1:3], a[:, 3]


def nearest_index(sorted_t: np.ndarray, query: np.ndarray) -> np.ndarray:
    """[Q] index of the nearest entry of sorted_t [K] (K >= 1) to each query stamp."""
    if len(sorted_t) == 1:
        return np.zeros(len(query), np.int64)
    j = np.clip(np.searchsorted(sorted_t, query), 1, len(sorted_t) - 1)
    return np.where(np.abs(sorted_t[j - 1] - query) <= np.abs(sorted_t[j] - query), j - 1, j)


def visible_points(uv: np.ndarray, z: np.ndarray, size_wh: tuple[int, int], cell: int = 4,
                   tolerance: float = 0.1) -> np.ndarray:
    """[N] bool: points not hidden behind a nearer point of the same cell x cell pixel cell
    (a point z-buffer: kept when z <= (1 + tolerance) * the cell's nearest z)."""
    if len(z) == 0:
        return np.zeros(0, bool)
    cols = -(-size_wh[0] // cell)
    key = (uv[:, 1] // cell).astype(np.int64) * cols + (uv[:, 0] // cell).astype(np.int64)
    nearest = np.full(int(key.max()) + 1, np.inf)
    np.minimum.at(nearest, key, z)
    return z <= nearest[key] * (1.0 + tolerance)


def _project_world(pts: np.ndarray, T_wc: np.ndarray, K: np.ndarray, size_wh: tuple[int, int]):
    """World points -> (uv [n, 2], z [n]) of those in front of the camera, inside the image and
    not occluded by a nearer point."""
    pc = (pts - T_wc[:3, 3]) @ T_wc[:3, :3]
    z = pc[:, 2]
    front = z > 1e-3
    uv = pc[front, :2] / z[front, None] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    z = z[front]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= size_wh[0] - 1) & (uv[:, 1] >= 0) \
        & (uv[:, 1] <= size_wh[1] - 1)
    uv, z = uv[inside], z[inside]
    keep = visible_points(uv, z, size_wh)
    return uv[keep], z[keep]


def trajectory_frames(seq: Sequence, size_hw: tuple[int, int], trajectory: str | Path,
                      points: str | Path | None = None, max_points: int = 512,
                      max_time_diff: float = 0.02, observations: str | Path | None = None,
                      warn_unposed: bool = True) -> Iterator[RefineFrame]:
    """Frames posed by an external TUM trajectory (pose within max_time_diff seconds of the
    frame, else the frame is lost) with map points from `observations` (what each frame saw,
    see `read_observations`) or world `points` (.npy [M, 3], projected with a visibility test).
    The files are read and checked here, before the first frame is asked for; frames without a
    pose are counted in a warning (warn_unposed).
    """
    if points is not None and observations is not None:
        raise ValueError("pass either world points or an observations file, not both")
    t, T = read_trajectory(Path(trajectory))
    stamps = np.asarray(seq.timestamps, np.float64)
    j = nearest_index(t, stamps)
    posed = np.abs(t[j] - stamps) <= max_time_diff
    if not posed.any():
        hint = "are both in the same clock?"
        if t.max() > 1e11 >= stamps.max():  # past the year 5000 in seconds
            hint = ("its stamps look like nanoseconds (ORB-SLAM3 writes EuRoC trajectories so): "
                    "divide the first column by 1e9")
        raise ValueError(f"trajectory {trajectory}: no pose within {max_time_diff} s of any frame "
                         f"of {seq.name} (trajectory {t[0]:.3f}-{t[-1]:.3f} s, frames "
                         f"{stamps[0]:.3f}-{stamps[-1]:.3f} s): {hint}")
    pts = None
    if points is not None:
        try:
            pts = _read_ply_xyz(points) if str(points).lower().endswith(".ply") else \
                np.asarray(np.load(points), np.float64)
        except (OSError, ValueError, TypeError):
            raise ValueError(f"points file {points}: not a .npy array of numbers or a PLY of "
                             "vertices (an ASCII PLY such as gr-jax slam's map_points.ply); "
                             "save the [M, 3] world points with numpy.save") from None
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
            raise ValueError(f"points file {points}: expected finite [M, 3], got {pts.shape}")
    obs = None
    if observations is not None:
        o_t, o_uv, o_d = read_observations(observations)
        frame_of = nearest_index(stamps, o_t)
        near = np.abs(stamps[frame_of] - o_t) <= max_time_diff
        if len(o_t) and not near.any():
            raise ValueError(f"observations {observations}: none lies within {max_time_diff} s "
                             f"of a frame of {seq.name} (observations {o_t.min():.3f}-"
                             f"{o_t.max():.3f} s, frames {stamps[0]:.3f}-{stamps[-1]:.3f} s): "
                             "are both in the same clock?")
        obs = (frame_of[near], o_uv[near], o_d[near])
    if warn_unposed and not posed.all():  # after every file is checked: errors stay one line
        warnings.warn(f"trajectory {trajectory}: {int((~posed).sum())} of {len(stamps)} frames of "
                      f"{seq.name} have no pose within {max_time_diff} s (trajectory "
                      f"{t[0]:.3f}-{t[-1]:.3f} s) and are taken as lost", stacklevel=2)
    return _trajectory_frames(seq, size_hw, posed, T[j], pts, obs, max_points)


def _read_ply_xyz(path) -> np.ndarray:
    """[M, 3] vertex positions of a PLY point file (read as the EuRoC reader reads its cloud)."""
    import trimesh

    try:
        pts = np.asarray(trimesh.load(path, process=False).vertices, np.float64)
    except Exception:  # trimesh raises many types on a bad file (a Scene has no vertices)
        raise ValueError("not a PLY of vertices") from None
    if not len(pts):
        raise ValueError("no vertices")
    return pts.reshape(-1, 3)


def _trajectory_frames(seq: Sequence, size_hw: tuple[int, int], posed: np.ndarray,
                       T_frame: np.ndarray, pts: np.ndarray | None, obs: tuple | None,
                       max_points: int) -> Iterator[RefineFrame]:
    """The frames of `trajectory_frames` (T_frame [N, 4, 4]: each frame's nearest pose)."""
    net = rescale(seq.intrinsics, (size_hw[1], size_hw[0]))
    K = np.asarray(net.K, np.float64)
    rng = np.random.default_rng(0)
    for i in range(len(seq)):
        f = seq[i]
        image = network_image(f.rgb, size_hw)
        if not posed[i]:
            yield RefineFrame(i, f.timestamp, image, np.eye(4, dtype=np.float32),
                              *pad_points(np.zeros((0, 2)), np.zeros(0), max_points),
                              tracking_ok=False)
            continue
        T_wc = T_frame[i]
        uv, d = np.zeros((0, 2)), np.zeros(0)
        if pts is not None:
            uv, d = _project_world(pts, T_wc, K, (net.width, net.height))
        elif obs is not None:
            sel = obs[0] == i
            uv = scale_uv(obs[1][sel], seq.intrinsics, net)
            d = obs[2][sel]
            ok = (d > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= net.width - 1) & (uv[:, 1] >= 0) \
                & (uv[:, 1] <= net.height - 1)
            uv, d = uv[ok], d[ok]
        yield RefineFrame(i, f.timestamp, image, T_wc.astype(np.float32),
                          *pad_points(uv, d, max_points, rng))


class ScaleAlignment:
    """Monocular trajectories have an arbitrary scale; refinement's losses are metric. This
    rescales poses and map-point depths by s = argmin sum (d_cnn - s d_map)^2 (paper Eq. 1)
    over the map points of the first `n_frames` tracked frames that have points (the paper
    aligns for five steps after initialisation), d_cnn the pretrained network's depth.

    The sum runs over the points whose ratio d_cnn / d_map lies within `inlier_factor` of the
    median ratio: least squares weighs each point by d_map^2, so one far point of near-zero
    parallax (seen at 300x the frame's median depth in a SLAM map) outweighs hundreds of good
    ones and scales the map down to a standstill, where no keyframe is ever taken.

    `frames(iterator)` yields the rescaled frames; `scale` is set once the first frames are in.
    """

    def __init__(self, predict, n_frames: int = 5, min_points: int = 10,
                 inlier_factor: float = 3.0):
        self.predict = predict  # images [B, h, w, 3] -> depth [B, h, w]
        self.n_frames = n_frames
        self.min_points = min_points
        self.inlier_factor = inlier_factor
        self.scale: float | None = None

    def _estimate(self, buffered: list[RefineFrame]) -> float:
        use = [f for f in buffered if f.tracking_ok and f.mp_mask.sum() >= self.min_points]
        if not use:
            raise ValueError("scale alignment: no tracked frame among the first "
                             f"{len(buffered)} has {self.min_points}+ map points; pass map points "
                             "(--observations or --points), or --trajectory-scale metric if the "
                             "trajectory is metric")
        depth = self.predict(np.stack([f.image for f in use]))
        cnn, mp = [], []
        for f, d in zip(use, depth, strict=True):
            d_cnn, d_map = depth_at_points(np.asarray(d), f)
            cnn.append(d_cnn)
            mp.append(d_map)
        d_cnn, d_map = np.concatenate(cnn), np.concatenate(mp)
        if not d_map.size:
            raise ValueError("scale alignment: the map points have no valid depth")
        log_ratio = np.log(d_cnn / d_map)
        inlier = np.abs(log_ratio - np.median(log_ratio)) <= np.log(self.inlier_factor)
        return float(d_cnn[inlier] @ d_map[inlier]) / float(d_map[inlier] @ d_map[inlier])

    def _apply(self, f: RefineFrame) -> RefineFrame:
        T = f.T_wc.copy()
        T[:3, 3] *= self.scale
        return dataclasses.replace(f, T_wc=T, mp_depth=(f.mp_depth * self.scale).astype(
            np.float32))

    def frames(self, frames: Iterable[RefineFrame]) -> Iterator[RefineFrame]:
        it = iter(frames)
        buffered: list[RefineFrame] = []
        for f in it:
            buffered.append(f)
            good = sum(g.tracking_ok and g.mp_mask.sum() >= self.min_points for g in buffered)
            if good >= self.n_frames:
                break
        self.scale = self._estimate(buffered)
        for f in buffered:
            yield self._apply(f)
        for f in it:
            yield self._apply(f)
