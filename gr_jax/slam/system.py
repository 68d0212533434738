"""The SLAM system: `Slam(intrinsics, cfg).track(image, timestamp) -> TrackResult`.

States: NOT_INITIALIZED until a two-frame initialisation (or a depth-seeded one) succeeds,
then OK while tracking holds, LOST when it fails. Frame poses are kept relative to their
reference keyframe, so `trajectory()` follows every keyframe correction local BA makes.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import threading
from collections.abc import Callable

import cv2
import numpy as np

from gr_jax.flow import checked_flow, make_flow
from gr_jax.flow.base import FlowEstimator
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.poses_np import orthonormalize, rotation_angle
from gr_jax.slam import tracking as trk
from gr_jax.slam.bridge import Bridge, as_rgb, depth_at, depth_ratio, flow_rotation, network_depth
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.final_alignment import align_observations, point_depth_error
from gr_jax.slam.frontend import OrbExtractor, to_gray
from gr_jax.slam.initializer import Initializer
from gr_jax.slam.local_mapping import (
    BundleAdjuster,
    LocalMapper,
    note_prior_ratio,
    points_from_depth,
)
from gr_jax.slam.map import KeyFrame, Map
from gr_jax.slam.mapping_thread import MappingThread
from gr_jax.slam.relocalization import align_candidates, candidate_keyframes, relocalize
from gr_jax.slam.tracking import Frame, PoseOptimizer, optimize_frame, project
from gr_jax.slam.tracks import FlowTracks, follow_tracks, start_tracks, track_endpoints


class TrackingState(enum.IntEnum):
    NOT_INITIALIZED = 0
    OK = 1
    LOST = 2


@dataclasses.dataclass
class FramePoints:
    """Map points the frame observes, filtered for refinement: point_ids [n], uv [n, 2] px,
    depth [n] metres (map units) in this camera."""

    point_ids: np.ndarray
    uv: np.ndarray
    depth: np.ndarray


@dataclasses.dataclass
class TrackResult:
    """One frame's output; T_wc [4, 4] is finite in every state (the last good pose if lost)."""

    state: TrackingState
    T_wc: np.ndarray
    n_tracked: int
    frame_points: FramePoints


def _empty_points() -> FramePoints:
    return FramePoints(np.zeros(0, np.int64), np.zeros((0, 2), np.float32), np.zeros(0, np.float32))



def largest_map(ok: np.ndarray, maps: np.ndarray) -> np.ndarray:
    """[N] bool: the tracked frames (ok [N]) of the map holding the most of them, from
    `Slam.map_ids()` (maps [N], -1 for frames without a pose); all False without any. Each map
    has its own frame and (monocular) scale, so a run is evaluated on one map at a time."""
    if not (ok & (maps >= 0)).any():
        return np.zeros_like(ok)
    return ok & (maps == np.bincount(maps[ok & (maps >= 0)]).argmax())

class Slam:
    """Flow-guided monocular ORB SLAM (tracking + initialisation + local mapping)."""

    def __init__(self, intrinsics: Intrinsics, cfg: SlamConfig | None = None,
                 flow: FlowEstimator | None = None,
                 depth_prior: Callable[[np.ndarray], np.ndarray] | None = None):
        self.cfg = cfg or SlamConfig()
        # image [H, W, 3] float RGB in [0, 1] -> depth [h, w] metres, any h, w: the depth
        # network that scales a map placed after a loss (bridge_scale "cnn") and gives
        # monocular keyframes their prior depth (scale_prior_*); built from cfg.bridge_model
        # when needed and not given
        self._depth_prior = depth_prior
        self._scale_prior = self.cfg.mode == "mono" and (self.cfg.scale_prior_baseline > 0 or
                                                         self.cfg.scale_prior_gate > 1 or
                                                         self.cfg.seed_prior_below > 0)
        if (self.cfg.bridge_scale == "cnn" or self._scale_prior) and depth_prior is None:
            self._depth_prior = network_depth(self.cfg.bridge_model)
        # this and the last frame's input (bridge "cnn", scale_prior_*)
        self._image: np.ndarray | None = None
        self._prev_image: np.ndarray | None = None
        self.intrinsics = intrinsics
        self.width, self.height = int(intrinsics.width), int(intrinsics.height)
        self.K = np.asarray(intrinsics.K, np.float64)
        self.flow = flow or make_flow(self.cfg.flow, self.cfg.flow_preset)
        self._tracked_ref: KeyFrame | None = None  # the reference keyframe _track judged by
        self.orb = OrbExtractor(self.cfg)
        self.opt = PoseOptimizer(self.K, self.cfg, 2 * self.cfg.n_features)
        self.ba = BundleAdjuster(self.K, self.cfg)
        self.mapper = LocalMapper(self.K, self.cfg, self.ba, (self.width, self.height))
        self.initializer = Initializer(self.K, self.cfg)
        self.map = Map()
        self.state = TrackingState.NOT_INITIALIZED
        cv2.setRNGSeed(self.cfg.seed)
        self._index = 0
        self._last_t = -np.inf
        self._depth: np.ndarray | None = None  # the current frame's depth (pRGBD)
        self._prev_gray: np.ndarray | None = None
        self._last: Frame | None = None
        self._velocity: np.ndarray | None = None
        self._ref_kf: KeyFrame | None = None
        self._last_kf_index = 0
        self._last_kf_id = -1  # the keyframe tracking made last (keyframe_max_rotation_deg)
        self._tracks: FlowTracks | None = None  # untied keyframe features followed by flow
        self._lost_frames = 0
        self._last_good_T = np.eye(4)
        self._bridge: Bridge | None = None  # dead reckoning since a loss (slam.bridge_*)
        # per frame: (timestamp, state, reference keyframe id, T_ref_cur)
        self._frames: list[tuple[float, TrackingState, int, np.ndarray]] = []
        self._map_index = 0  # the map index of the current map's frames (see map_ids)
        self._map_count = 0  # maps started so far - 1 (a new one after a reset)
        # earlier maps kept for alignment (slam.align_maps): (map, its map index)
        self._old_maps: list[tuple[Map, int]] = []
        self._aligned = True  # the current map is in an earlier map's frame (or is the first)
        # one entry per new map aligned to an earlier one; "dropped": True once that map was
        # dropped as too small to keep (its frames are then LOST)
        self.alignments: list[dict] = []
        # one entry per map started: {"frame": the frame it started at, "reference": the
        # frame of its first keyframe (the same frame for a start from depth), "points": the
        # points it started with}
        self.map_starts: list[dict] = []
        # per placement by motion, what its scale was judged on, for diagnostics against true
        # depth: {"frame", "scale", "old": (frame index, z [n], uv [n, 2]) of the lost map's
        # last tracked frame, "new": the same of the new map's second keyframe}
        self.placement_points: list[dict] = []
        self._alignment: dict | None = None  # the current map's entry, if it was aligned
        # frame index -> (timestamp, points) returned by track() in a map not yet aligned: its
        # depths are rescaled into late_frame_points() if the map is aligned later
        self._unaligned_points: dict[int, tuple[float, FramePoints]] = {}
        self._frame_map: list[int] = []  # per frame: the map its pose is in, -1 if unposed
        # the latest backfill_frames frames, for posing unposed ones later (see _backfill)
        self._recent: collections.deque[Frame] = collections.deque(
            maxlen=self.cfg.backfill_frames)
        # a backfill waiting for the map to grow: (first keyframe id, the frames to pose)
        self._pending_backfill: tuple[int, list[Frame]] | None = None
        # frame index -> (timestamp, the points it observes) of frames posed by backfill
        self._late_points: dict[int, tuple[float, FramePoints]] = {}
        # frame index -> (its map, point ids [n], pixels [n, 2]) of the tracked frames' tied
        # features (final_frame_points)
        self._observed: dict[int, tuple[Map, np.ndarray, np.ndarray]] = {}
        # frame index -> [H, W] uint8 gray of keyframes and of recent frames that may become
        # one (slam.final_alignment; see _keep_image)
        self._images: dict[int, np.ndarray] = {}
        self._final_done = False
        self.final_summary: list[dict] = []  # one entry per finish() that refined the map
        self._lock = threading.RLock()  # the map, shared with a mapping thread
        self._worker = MappingThread(self.mapper, self._lock) if self.cfg.threads else None

    # -- public views ------------------------------------------------------------------------
    def flush(self) -> None:
        """Wait until local mapping has processed every keyframe (threads on; else a no-op)."""
        if self._worker is not None:
            self._worker.wait()

    def finish(self) -> None:
        """End of the stream: run the work still waiting for later frames (a backfill deferred
        by slam.backfill_after_keyframes), wait for local mapping, then (slam.final_alignment)
        align the current map's observations and adjust all its keyframes. Frames it poses
        were reported unposed when they came, and the final BA moves the others:
        `trajectory()` and `final_frame_points()` have the poses after it."""
        self.flush()  # a mapping thread maps its queued keyframes first
        with self._lock:
            self._run_pending_backfill()
        self.flush()
        if self.cfg.final_alignment and not self._final_done:
            with self._lock:
                self._final_refinement()
            self._final_done = True

    def _final_refinement(self) -> None:
        """The current map, once it has 3 keyframes: its keyframe observations aligned to
        their points' reference patches (`final_alignment.align_observations`), the frames
        that are keyframes then observing at the aligned pixels, and a BA over all of its
        keyframes (the two oldest held; at most slam.final_ba_max_keyframes, the latest) with
        slam.final_ba_iterations. Earlier maps are left as they are: their frames' poses were
        frozen in world coordinates when the map was left (see _reset_map)."""
        mp = self.map
        if len(mp.keyframes) < 3:
            return
        cfg = self.cfg
        counts = align_observations(mp, self._images, cfg.final_align_window,
                                    cfg.final_align_levels, cfg.final_align_max_fb_px,
                                    cfg.final_align_max_shift_px, cfg.final_align_drop_above)
        for kf in mp.keyframes.values():  # a keyframe's frame observes what the keyframe does
            rec = self._observed.get(kf.frame_index)
            if rec is None or rec[0] is not mp:
                continue
            _, pid, uv = rec
            f = np.flatnonzero(kf.point_ids >= 0)
            where = dict(zip(kf.point_ids[f].tolist(), f.tolist(), strict=True))
            at = np.array([where.get(p, -1) for p in pid.tolist()], np.int64)
            uv = uv.copy()
            uv[at >= 0] = kf.features.uv[at[at >= 0]]
            self._observed[kf.frame_index] = (mp, pid, uv)
        info = {}
        if cfg.final_ba_iterations > 0:
            ba = BundleAdjuster(self.K, dataclasses.replace(
                cfg, local_ba_iterations=cfg.final_ba_iterations))
            # the reduced camera system is dense: past final_ba_max_keyframes, the latest that
            # many (by frame) are adjusted, their covisible earlier keyframes held
            kfs = sorted(mp.keyframes, key=lambda k: mp.keyframes[k].frame_index)
            cap = cfg.final_ba_max_keyframes
            info = ba(mp, kfs, []) if len(kfs) <= cap else ba(mp, kfs[-cap:])
        self.final_summary.append({**counts, "keyframes": len(mp.keyframes),
                                   "ba_rmse_px": info.get("final_rmse_px"),
                                   "ba_outliers": info.get("outliers")})

    def _keep_image(self, index: int, gray: np.ndarray) -> None:
        """Keep frame index's gray for final_alignment while the frame is, or can still
        become, a keyframe of the current map: its keyframes, the initialiser's reference,
        the frames a backfill may pose (slam.backfill_frames, and those of a deferred one).
        About 77 kB per kept frame at 320x240."""
        self._images[index] = gray
        if index % 32:
            return
        keep = {kf.frame_index for kf in self.map.keyframes.values()}
        keep.add(self.initializer.ref_index)
        keep.update(f.index for f in self._recent)
        if self._pending_backfill is not None:
            keep.update(f.index for f in self._pending_backfill[1])
        for i in [i for i in self._images if i < index and i not in keep]:
            del self._images[i]

    @property
    def keyframes(self) -> list[KeyFrame]:
        self.flush()
        return [self.map.keyframes[k] for k in sorted(self.map.keyframes)]

    @property
    def map_points(self) -> np.ndarray:
        """[M, 3] world positions of the valid map points."""
        self.flush()
        return self.map.all_points()[1]

    def trajectory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(timestamps [N] float64, T_wc [N, 4, 4], state [N] int) of every frame so far.

        Rotations are returned as the nearest rotation matrices: the float32 solvers leave them
        up to ~1e-4 off SO(3), which an evaluation from the trace would read as rotation error."""
        self.flush()
        t = np.array([f[0] for f in self._frames], np.float64)
        states = np.array([int(f[1]) for f in self._frames], np.int64)
        T = orthonormalize(np.stack([self._world_pose(kf, T_rc)
                                     for _, _, kf, T_rc in self._frames])) \
            if self._frames else np.zeros((0, 4, 4))
        return t, T, states

    def late_frame_points(self) -> list[tuple[float, FramePoints]]:
        """(timestamp, frame points) of the frames posed after they came (backfill), or whose
        map was aligned to an earlier one after they came (their depths rescaled), oldest
        first: what their TrackResult would have held, for refinement's observation input."""
        return [self._late_points[i] for i in sorted(self._late_points)]

    def map_ids(self) -> np.ndarray:
        """[N] index of the map each frame's pose lives in (a new map, with its own frame and
        scale, starts after a reset), -1 for frames without a pose."""
        return np.array(self._frame_map, np.int64)

    def _world_pose(self, kf_id: int, T_rc: np.ndarray) -> np.ndarray:
        kf = self.map.keyframes.get(kf_id)
        return T_rc if kf is None else kf.T_wc @ T_rc

    # -- the per-frame entry point -----------------------------------------------------------
    def track(self, image: np.ndarray, timestamp: float,
              depth: np.ndarray | None = None) -> TrackResult:
        """Track one frame ([H, W] / [H, W, 3], uint8 or float in [0, 1]) at `timestamp` s;
        depth [H, W] metres (pRGBD, see SlamConfig.mode; non-finite or out of range: none)."""
        if self._worker is not None:
            self._worker.raise_error()
            self._worker.yield_to_mapping()
        with self._lock:
            return self._track_frame(image, timestamp, depth)

    def _track_frame(self, image: np.ndarray, timestamp: float,
                     depth: np.ndarray | None = None) -> TrackResult:
        t = float(timestamp)
        if not np.isfinite(t) or t <= self._last_t:
            raise ValueError(f"timestamp {timestamp!r}: expected finite and after "
                             f"{self._last_t:.6f}")
        gray = to_gray(image, (self.width, self.height))
        if self._depth_prior is not None and (self.cfg.bridge_scale == "cnn" or
                                              self._scale_prior):
            self._image = np.array(image, copy=True)  # the caller may reuse its buffer
        if self.cfg.final_alignment and np.shares_memory(gray, np.asarray(image)):
            gray = gray.copy()  # kept for the end of the run: not the caller's buffer
        self._final_done = False  # a later finish() aligns again, the new frames too
        self._depth = None if depth is None else self._check_depth(depth, gray.shape)
        frame = Frame(self._index, t, self.orb(gray), np.zeros(0, np.int64), np.eye(4))
        frame.sync()
        flow = None
        if self.cfg.flow_prior and self._prev_gray is not None:
            flow = checked_flow(self.flow, self._prev_gray, gray, self.cfg.flow_fb_max_error) \
                + ((self._prev_gray, gray),)
        n = 0
        if self.state != TrackingState.OK:
            self._step_bridge(frame, flow)
        if self.state == TrackingState.NOT_INITIALIZED:
            # a map from depth starts where the last one left off (the identity at first):
            # same scale, so a frame lost in between leaves the trajectory whole
            n = self._initialize(frame, flow) if self._depth is None else \
                self._start_from_depth(frame, self._depth, self._last_good_T)
        elif self.state == TrackingState.OK:
            n = self._track(frame, flow)
            if self._too_few(n, self._tracked_ref):
                self._lose()
                self._step_bridge(frame, flow)
        else:
            n = self._relocalize(frame)
            if not self._too_few(n, self._ref_kf):
                self.state = TrackingState.OK
            else:
                self._lost_frames += 1
                if 0 < self.cfg.reinit_after_lost <= self._lost_frames:
                    self._reset_map()
        self._finish(frame, gray, t)
        return self._result(frame, n)

    def initialize_from_depth(self, image: np.ndarray, timestamp: float, depth: np.ndarray,
                              T_wc: np.ndarray | None = None) -> TrackResult:
        """Start the map from one frame with depth [H, W] metres (pRGBD / RGB-D start): its
        features with depth in [slam.depth_min, slam.depth_max] become the points, and the
        keyframe keeps that depth (local BA holds those observations to it)."""
        with self._lock:
            return self._initialize_from_depth(image, timestamp, depth, T_wc)

    def _initialize_from_depth(self, image, timestamp, depth, T_wc) -> TrackResult:
        t = float(timestamp)
        gray = to_gray(image, (self.width, self.height))
        d = self._check_depth(depth, gray.shape)
        self._depth = d
        feats = self.orb(gray)
        frame = Frame(self._index, t, feats, np.full(len(feats), -1, np.int64), np.eye(4))
        n = self._start_from_depth(frame, d, T_wc)
        if n == 0:
            raise ValueError(f"depth: fewer than slam.init_min_triangulated = "
                             f"{self.cfg.init_min_triangulated} features with valid depth")
        self._finish(frame, gray, t)
        return self._result(frame, n)

    def _check_depth(self, depth, shape) -> np.ndarray:
        d = np.asarray(depth, np.float64)
        if d.shape != shape:
            raise ValueError(f"depth: expected {shape}, got {d.shape}")
        return d

    def _feature_depth(self, features, depth: np.ndarray) -> np.ndarray:
        """[N] depth at the features' nearest pixels, 0 where none (non-finite, outside
        [depth_min, depth_max])."""
        r = np.clip(np.rint(features.uv).astype(int), 0, [self.width - 1, self.height - 1])
        return self._in_depth_range(depth[r[:, 1], r[:, 0]])

    def _in_depth_range(self, z: np.ndarray) -> np.ndarray:
        """z [N], 0 where non-finite or outside [depth_min, depth_max]."""
        ok = np.isfinite(z) & (z >= self.cfg.depth_min) & (z <= self.cfg.depth_max)
        return np.where(ok, z, 0.0)

    def _points_from_depth(self, kf: KeyFrame, skip: np.ndarray | None = None) -> int:
        """Points for kf's untied features with depth (ORB-SLAM's RGB-D keyframe points), but
        those in skip [N] (ends of flow tracks, which local mapping triangulates with the
        keyframe they started in: two observations, not one)."""
        return points_from_depth(self.map, kf, kf.depth, self.K, skip)

    def _start_from_depth(self, frame: Frame, depth: np.ndarray,
                          T_wc: np.ndarray | None = None) -> int:
        """A map from one frame with depth: its first keyframe at T_wc (default identity), its
        features with depth the points; 0 (still NOT_INITIALIZED) with too few of them."""
        z = self._feature_depth(frame.features, depth)
        if np.count_nonzero(z) < self.cfg.init_min_triangulated:
            return 0
        frame.T_wc = np.eye(4) if T_wc is None else np.asarray(T_wc, np.float64)
        frame.point_ids = np.full(len(frame.features), -1, np.int64)
        kf = self.map.add_keyframe(frame.index, frame.timestamp, frame.T_wc, frame.features,
                                   frame.point_ids, depth=z)
        n = self._points_from_depth(kf)
        self.map.recent = []  # the first keyframe's points are the map (no culling)
        frame.point_ids = kf.point_ids.copy()
        self._start_tracks(frame, kf)
        self._ref_kf = kf
        self._last_kf_id = kf.id
        self._last_kf_index = frame.index
        self._velocity = None
        self.state = TrackingState.OK
        self.map_starts.append(dict(frame=frame.index, reference=frame.index, points=int(n)))
        return n

    # -- initialisation ----------------------------------------------------------------------
    def _initialize(self, frame: Frame, flow) -> int:
        """Two-frame initialisation; on success the map holds two keyframes, scaled to a median
        scene depth of 1 in the first, and the state turns OK."""
        init = self.initializer
        out = init.step(frame.features, frame.index, frame.timestamp, flow)
        frame.sync()
        if out is None:
            return 0
        res, m = out
        ref = init.ref
        good = np.flatnonzero(res.good)
        mp = Map()
        kf0 = mp.add_keyframe(init.ref_index, init.ref_timestamp, np.eye(4), ref,
                              np.full(len(ref), -1, np.int64))
        kf1 = mp.add_keyframe(frame.index, frame.timestamp, np.linalg.inv(res.T_21),
                              frame.features, np.full(len(frame.features), -1, np.int64))
        ids = mp.add_points(res.points[good], kf0, good)
        for pid, r in zip(ids, good, strict=True):
            mp.add_observation(int(pid), kf1, int(m[r]))
        self.ba(mp, [kf1.id], [kf0.id])
        ids, X = mp.all_points()
        z = X[:, 2]
        if ids.size < self.cfg.init_min_triangulated or np.median(z) <= 0:
            init.reset(frame.features, frame.index, frame.timestamp)
            return 0
        s = 1.0 / np.median(z)
        mp.xyz[ids] *= s
        kf1.T_wc[:3, 3] *= s
        mp.update_descriptors(ids)
        kf1.prior_depth = self._keyframe_prior(kf1)
        note_prior_ratio(mp, kf1)  # the map's first prior scale (scale_prior_*)
        self.map = mp
        init.tried = 0
        self.map_starts.append(dict(frame=frame.index, reference=int(init.ref_index),
                                    points=int(ids.size)))
        frame.point_ids = kf1.point_ids.copy()
        frame.T_wc = kf1.T_wc.copy()
        self._start_tracks(frame, kf1)
        self._ref_kf = kf1
        self._last_kf_id = kf1.id
        self._last_kf_index = frame.index
        self._velocity = None
        self.state = TrackingState.OK
        # the reference frame is now posed too: it is the first keyframe; the frames waited
        # through are tracked against the new map from the reference features they followed
        waited = {t: (uv, alive) for _, t, uv, alive in init.history
                  if t != frame.timestamp}
        for i, (t, _, _, _) in enumerate(self._frames):
            if t == init.ref_timestamp:
                self._frames[i] = (t, TrackingState.OK, kf0.id, np.eye(4))
                self._frame_map[i] = self._map_index
                self._observe(Frame(i, t, kf0.features, kf0.point_ids, np.eye(4)))
            elif t in waited:
                T = self._pose_waited(kf0, kf1, *waited[t])
                if T is not None:
                    self._frames[i] = (t, TrackingState.OK, kf0.id, T)
                    self._frame_map[i] = self._map_index
                    uv, alive = waited[t]  # it observed the reference features it followed
                    r = np.flatnonzero(alive & (kf0.point_ids >= 0))
                    self._observed[i] = (self.map, kf0.point_ids[r].copy(), uv[r].copy())
        self._chain(frame, kf0, kf1)
        ref_t = init.ref_timestamp
        before = [f for f in self._recent if f.timestamp < ref_t]
        if before and self.cfg.backfill_after_keyframes > len(mp.keyframes):
            self._pending_backfill = (kf0.id, before)
        elif before and self._backfill(kf0, before):
            # keyframes made going back may have moved it, culled or fused its points
            frame.T_wc, frame.point_ids = kf1.T_wc.copy(), kf1.point_ids.copy()
        return int(ids.size)

    def _run_pending_backfill(self) -> None:
        """The deferred backfill, if one waits and its first keyframe is still in the map."""
        pending, self._pending_backfill = self._pending_backfill, None
        if pending is not None and pending[0] in self.map.keyframes:
            self._backfill(self.map.keyframes[pending[0]], pending[1])

    def _backfill(self, kf0: KeyFrame, frames: list[Frame]) -> int:
        """Pose the unposed frames just before a new map's reference (earlier references that
        never initialised, frames lost before a reset, frames of a map too small to keep),
        newest first, among the latest backfill_frames: each is tracked backwards against the
        new map from the pose of the frame after it (constant velocity in reverse), until a
        posed frame or one that tracks fewer than min_tracked points. Where the keyframe rule
        asks for one (counted backwards), the frame becomes a keyframe and local mapping runs
        (synchronous mapping only), so the map grows into what the earlier frames saw.
        Returns how many frames were posed.

        frames: the unposed frames before kf0's, oldest first; a frame's index is its row in
        the trajectory. They were reported unposed when they came; `trajectory()` has their
        poses from now on."""
        ref_kf = kf0
        T_next, velocity, posed = kf0.T_wc.copy(), None, 0
        after = self._frames[kf0.frame_index + 1] \
            if kf0.frame_index + 1 < len(self._frames) else None
        if after is not None and after[1] == TrackingState.OK and after[2] >= 0:
            # the first step back repeats the reference's first step forward, reversed
            velocity = np.linalg.inv(self._world_pose(after[2], after[3])) @ kf0.T_wc
        for f in reversed(frames):
            i = f.index
            if self._frames[i][1] == TrackingState.OK:
                break
            f.T_wc = T_next @ velocity if velocity is not None else T_next.copy()
            f.point_ids = np.full(len(f.features), -1, np.int64)
            # the untied frame has no local keyframes yet: the first round searches ref_kf's
            # points at the predicted pose, the second the local map at the refined pose
            n, _ = self._local_map_round(f, [ref_kf.id])
            if n >= self.cfg.min_tracked:
                n, _ = self._local_map_round(f)
            if n < self.cfg.min_tracked:
                break
            self.map.n_found[f.point_ids[f.tied()]] += 1
            velocity, T_next = np.linalg.inv(T_next) @ f.T_wc, f.T_wc.copy()
            back = ref_kf.frame_index - f.index  # frames since the keyframe, going back
            if self._worker is None and self._need_keyframe(f, n, ref_kf, back):
                ref_kf = self.map.add_keyframe(f.index, f.timestamp, f.T_wc, f.features,
                                               f.point_ids)
                self.mapper.process(self.map, ref_kf)
                f.T_wc, f.point_ids = ref_kf.T_wc.copy(), ref_kf.point_ids.copy()
            self._frames[i] = (f.timestamp, TrackingState.OK, ref_kf.id,
                               np.linalg.inv(ref_kf.T_wc) @ f.T_wc)
            self._frame_map[i] = self._map_index
            self._late_points[i] = (f.timestamp, self._frame_points(f))
            self._observe(f)
            posed += 1
        return posed

    def _pose_waited(self, kf0: KeyFrame, kf1: KeyFrame, uv: np.ndarray, alive: np.ndarray
                     ) -> np.ndarray | None:
        """Motion-only BA of a frame between the two initial keyframes from the reference
        features it followed (uv [R, 2], alive [R]) -> T_wc, or None below min_tracked."""
        r = np.flatnonzero(alive & (kf0.point_ids >= 0))
        r = r[self.map.valid[kf0.point_ids[r]]]
        if r.size < self.cfg.min_tracked:
            return None
        T0 = np.eye(4)
        T0[:3, 3] = 0.5 * kf1.T_wc[:3, 3]  # between the two: the optimiser refines it
        T, inl = self.opt(T0, self.map.xyz[kf0.point_ids[r]], uv[r],
                          kf0.features.octave[r])
        return T if inl.sum() >= self.cfg.min_tracked else None

    # -- tracking ----------------------------------------------------------------------------
    def _track(self, frame: Frame, flow) -> int:
        prev, cfg = self._last, self.cfg
        T_pred = prev.T_wc @ self._velocity if self._velocity is not None else prev.T_wc.copy()
        frame.T_wc = T_pred.copy()
        if flow is not None and self._tracks is not None:  # before carried features exist
            self._tracks = follow_tracks(self._tracks, flow[0], flow[1], frame.features, cfg,
                                         flow[2])
        if self._worker is not None:  # points the mapping thread erased since prev
            tied = prev.point_ids >= 0
            tied[tied] = ~self.map.valid[prev.point_ids[tied]]
            prev.point_ids[tied] = -1
        ok = False
        prior = self._motion_prior(prev, T_pred)
        if flow is not None:
            subset = trk.track_flow(prev, frame, flow[0], flow[1], cfg, flow[2])
            ok = optimize_frame(frame, self.map, self.opt, pose_only=subset, prior=prior) >= 10
        if not ok and self._velocity is not None:
            frame.point_ids[:], frame.T_wc = -1, T_pred.copy()
            if trk.track_motion_model(prev, frame, self.map, self.K, cfg, self.width,
                                  self.height) >= 20:
                ok = optimize_frame(frame, self.map, self.opt, prior=prior) >= 10
        if not ok and self._ref_kf is not None:
            frame.point_ids[:], frame.T_wc = -1, prev.T_wc.copy()
            if trk.track_reference(self._ref_kf.features, self._ref_kf.point_ids, frame, self.map,
                               cfg) >= 15:
                ok = optimize_frame(frame, self.map, self.opt) >= 10
        if not ok:
            frame.point_ids[:] = -1
            return 0
        n = self._track_local_map(frame, prior)
        self._tracked_ref = self._ref_kf
        if n >= cfg.min_tracked and self._need_keyframe(frame, n):
            self._insert_keyframe(frame)
            if self._pending_backfill is not None and \
                    len(self.map.keyframes) >= cfg.backfill_after_keyframes:
                self._run_pending_backfill()
                # the keyframe just made: the backfill's mapping may have moved it, culled or
                # fused its points
                frame.T_wc = self._ref_kf.T_wc.copy()
                frame.point_ids = self._ref_kf.point_ids.copy()
        return n

    def _too_few(self, n: int, ref: KeyFrame | None) -> bool:
        """A frame tracked with n inliers is lost: below min_tracked, or (flow prior) below
        both lost_min_tracked and lost_min_ratio of the points ref (its reference keyframe)
        tracks (SlamConfig.lost_min_tracked)."""
        cfg = self.cfg
        if n < cfg.min_tracked:
            return True
        if not cfg.flow_prior or n >= cfg.lost_min_tracked:
            return False
        if cfg.lost_min_ratio <= 0 or ref is None:
            return True
        _, pid = self.map.keyframe_points(ref)
        return n < cfg.lost_min_ratio * len(pid)

    def _motion_prior(self, prev: Frame, T_pred: np.ndarray
                      ) -> tuple[np.ndarray, float | np.ndarray] | None:
        """The constant-velocity model's camera centre as a weak prior of the pose (None when
        slam.motion_prior is 0 or there is no velocity yet). Its information is motion_prior
        observations' worth: a centre error e at the median depth d of prev's points moves
        them by about fx * e / d pixels, so info = motion_prior * (fx / d)^2 per squared map
        unit, which keeps the prior independent of the map's (monocular) scale.

        slam.motion_prior_gate > 0 confines it to the directions in which prev's own points
        held its centre with less information than motion_prior_gate observations' worth
        (same unit; rotation marginalised out), as a [3, 3] matrix; None when there are none."""
        if self.cfg.motion_prior <= 0 or self._velocity is None:
            return None
        t = prev.tied()
        if t.size < 3:
            return None
        X = self.map.xyz[prev.point_ids[t]]
        z = trk.project(prev.T_wc, X, self.K)[1]
        front = z > 0
        if front.sum() < 3:
            return None
        unit = (self.K[0, 0] / float(np.median(z[front]))) ** 2
        info = self.cfg.motion_prior * unit
        if self.cfg.motion_prior_gate <= 0:
            return T_pred[:3, 3].copy(), info
        S = self.opt.translation_information(prev.T_wc, X[front],
                                             prev.features.octave[t][front])
        ev, V = np.linalg.eigh(S)
        weak = ev < self.cfg.motion_prior_gate * unit
        if not weak.any():
            return None
        return T_pred[:3, 3].copy(), (V[:, weak] * info) @ V[:, weak].T

    def _local_map_round(self, frame: Frame, kfs: list[int] | None = None,
                         prior: tuple | None = None) -> tuple[int, list[int]]:
        """Project the points of keyframes kfs (default: the frame's local keyframes), match
        in windows, optimise; returns (inlier count, kfs)."""
        if kfs is None:
            kfs = trk.local_keyframes(self.map, frame, self.cfg.local_keyframes)
        trk.search_local_points(frame, self.map, kfs, self.K, self.cfg, self.width, self.height)
        return optimize_frame(frame, self.map, self.opt, prior=prior), kfs

    def _track_local_map(self, frame: Frame, prior: tuple | None = None) -> int:
        """Project the local map, match in windows, optimise; returns the inlier count."""
        n, kfs = self._local_map_round(frame, prior=prior)
        self.map.n_found[frame.point_ids[frame.tied()]] += 1
        if kfs:
            self._ref_kf = self.map.keyframes[kfs[0]]
        return n

    # -- failure -----------------------------------------------------------------------------
    def _lose(self) -> None:
        """Tracking failed: LOST; a map too small to relocalise against is dropped at once."""
        self.state = TrackingState.LOST
        self._lost_frames = 1
        self._tracks = None
        if len(self.map.keyframes) <= self.cfg.reinit_max_keyframes:
            self._bridge = None
            self._reset_map()
        else:  # the map is kept: a deferred backfill runs while it still holds the frames
            self._run_pending_backfill()
            self._bridge = self._start_bridge() if self.cfg.bridge_max_frames > 0 else None

    # -- the motion bridge across a loss (gr_jax/slam/bridge.py) ----------------------------
    def _start_bridge(self) -> Bridge | None:
        """A bridge from the last tracked frame of the map being lost: its world pose, the
        mean velocity of its centre over up to its last 5 tracked steps, the last step's
        rotation, the median depth of its points; None without a tracked frame with points."""
        last = self._last
        if last is None or not self._frames:
            return None
        steps = []
        for i in range(len(self._frames) - 1, max(-1, len(self._frames) - 7), -1):
            _, st, kf, T_rc = self._frames[i]
            if st != TrackingState.OK or kf < 0 or self._frame_map[i] != self._map_index:
                break
            steps.append((i, self._world_pose(kf, T_rc)))
        if not steps or steps[0][0] != last.index:
            return None
        (i1, T1), (i0, T0) = steps[0], steps[-1]
        v = (T1[:3, 3] - T0[:3, 3]) / (i1 - i0) if i1 > i0 else np.zeros(3)
        omega = T1[:3, :3].T @ steps[1][1][:3, :3] if len(steps) > 1 else np.eye(3)
        t = last.tied()
        z = project(last.T_wc, self.map.xyz[last.point_ids[t]], self.K)[1] if t.size else \
            np.zeros(0)
        if self.cfg.bridge_scale == "cnn":  # map units per network metre, the same points
            depth = self._network_ratio(self._prev_image, z, last.features.uv[t])
        else:
            depth = float(np.median(z[z > 0])) if (z > 0).any() else float("nan")
        return Bridge(self._map_index, {i1: T1.copy()}, v, omega, depth,
                      seen=(last.index, z, last.features.uv[t].copy()))

    def _network_ratio(self, image: np.ndarray | None, z: np.ndarray, uv: np.ndarray) -> float:
        """Median of z / the depth network's depth at uv (pixels of this camera): the map's
        units per network metre over points at camera depths z; nan with < 10 usable."""
        if image is None or self._depth_prior is None:
            return float("nan")
        return depth_ratio(z, uv, self._depth_prior(as_rgb(image)), (self.width, self.height))

    def _step_bridge(self, frame: Frame, flow) -> None:
        """Dead-reckon the frame's pose on the bridge; drop a bridge past bridge_max_frames."""
        b = self._bridge
        if b is None:
            return
        if frame.index - min(b.poses) > self.cfg.bridge_max_frames:
            self._bridge = None
            return
        b.step(frame.index, None if flow is None else
               flow_rotation(flow[0], flow[1], self.K, image=flow[2][0]))

    def _chain(self, frame: Frame, kf0: KeyFrame, kf1: KeyFrame) -> None:
        """Place a map just initialised (kf0 the identity, median depth 1 in it) at the
        bridge's pose of kf0's frame, in the lost map's frame and scale (see bridge.py)."""
        b, self._bridge = self._bridge, None
        if b is None:
            return
        f = np.flatnonzero(kf1.point_ids >= 0)
        z = project(kf1.T_wc, self.map.xyz[kf1.point_ids[f]], self.K)[1]
        if self.cfg.bridge_scale == "cnn":
            # the new map's units per network metre: scale = b.depth / this
            median = self._network_ratio(self._image, z, kf1.features.uv[f])
        else:
            median = 1.0  # the new map's median scene depth in kf0
        sim = b.sim3(kf0.frame_index, kf1.frame_index, kf1.T_wc, median, self.cfg.bridge_scale)
        if sim is None:
            return
        self.placement_points.append(dict(frame=frame.index, scale=sim[0], old=b.seen,
                                          new=(kf1.frame_index, z, kf1.features.uv[f].copy())))
        last_good = self._last_good_T  # the lost map's already: not moved
        self._apply_sim3(*sim, frame)
        self._last_good_T = last_good
        for i in range(len(self._frame_map)):
            if self._in_current_map(i):
                self._frame_map[i] = b.index
        self._map_index = b.index
        self._alignment = dict(frame=frame.index, to_map=b.index, scale=sim[0], kind="motion",
                               bridged_frames=kf0.frame_index - min(b.poses), dropped=False,
                               replaced=False)
        self.alignments.append(self._alignment)

    def _relocalize(self, frame: Frame) -> int:
        last = None if self._ref_kf is None else self._ref_kf.id
        cand = candidate_keyframes(self.map, last, self.cfg.relocalize_keyframes)
        k = relocalize(frame, self.map, self.K, self.cfg, self.opt, cand)
        if k is None:
            frame.point_ids[:] = -1
            return 0
        self._ref_kf = self.map.keyframes[k]
        n = self._track_local_map(frame)
        self._last_kf_index = frame.index  # no keyframe right after relocalisation (ORB-SLAM)
        return n

    def _reset_map(self) -> None:
        """Start over with a new map (NOT_INITIALIZED). Frames posed in the old map keep their
        world poses, except in a map too small to trust, whose frames are marked LOST."""
        small = len(self.map.keyframes) <= self.cfg.reinit_max_keyframes
        for i, (t, st, kf, T_rc) in enumerate(self._frames):
            if kf >= 0:
                st = TrackingState.LOST if small else st
                self._frames[i] = (t, st, -1, self._world_pose(kf, T_rc))
                if small:
                    self._frame_map[i] = -1
                    self._late_points.pop(i, None)
                    self._observed.pop(i, None)
        self._pending_backfill = None  # its frames stay unposed; a new map may pose them
        if small and self._alignment is not None:
            self._alignment["dropped"] = True
        self._alignment = None
        if not small and self.cfg.align_maps > 0:
            self._old_maps = (self._old_maps + [(self.map, self._map_index)])[
                -self.cfg.align_maps:]
        self.map = Map()
        self._map_count += 1
        self._map_index = self._map_count
        self._aligned = not self._old_maps
        self._unaligned_points = {}
        self.initializer.restart()
        self._ref_kf = None
        self._last = None
        self._velocity = None
        self._tracks = None
        self.state = TrackingState.NOT_INITIALIZED

    def _need_keyframe(self, frame: Frame, n: int, ref: KeyFrame | None = None,
                       since: int | None = None) -> bool:
        """ORB-SLAM's monocular rule: fewer tracked points than a fraction of the reference
        keyframe's, once `keyframe_min_frames` passed (synchronous mapping: standing in for
        "mapping is idle"), or `keyframe_max_frames` passed (flow keeps points tracked longer,
        so the map would otherwise stop growing); with `keyframe_max_rotation_deg`, also once the
        camera turned that far from the last keyframe (a fast pan; again after
        `keyframe_min_frames`). With a mapping thread, none while it is busy
        (ORB-SLAM interrupts its BA instead; an XLA solve cannot be interrupted). ref, since:
        the reference keyframe and the frames since it (default: tracking's)."""
        if self._worker is not None and not self._worker.idle():
            return False
        _, pid = self.map.keyframe_points(self._ref_kf if ref is None else ref)
        ref_tracked = sum(len(self.map.obs[p]) >= 2 for p in pid)
        since = frame.index - self._last_kf_index if since is None else since
        weak = n < self.cfg.keyframe_min_ratio * ref_tracked and n > 15
        if not weak and self.cfg.keyframe_max_rotation_deg > 0:
            last = ref if ref is not None else self.map.keyframes.get(self._last_kf_id)
            weak = last is not None and np.degrees(rotation_angle(
                last.T_wc[:3, :3].T @ frame.T_wc[:3, :3])) > self.cfg.keyframe_max_rotation_deg
        return bool(since >= self.cfg.keyframe_max_frames or
                    (weak and since >= self.cfg.keyframe_min_frames))

    def _insert_keyframe(self, frame: Frame) -> None:
        tracks, origin = self._tracks, None
        if tracks is not None and frame.tied().size < self.cfg.track_below_tied:
            # a map running thin: the flow tracks become points (their ends join the frame)
            tracks, origin = track_endpoints(tracks, frame.features, frame.point_ids)
            frame.sync()
        kf = self.map.add_keyframe(frame.index, frame.timestamp, frame.T_wc, frame.features,
                                   frame.point_ids, depth=None if self._depth is None else
                                   self._feature_depth(frame.features, self._depth))
        if kf.depth is None:
            kf.prior_depth = self._keyframe_prior(kf)
        else:
            n = len(kf.features)
            self._points_from_depth(kf, None if origin is None else origin[:n, 0] >= 0)
            frame.point_ids = kf.point_ids.copy()
        kept = None
        if self._worker is not None:  # its new points reach tracking through the local map
            if self._worker.idle():
                self._try_align(frame)  # before the thread takes the keyframe (see _try_align)
            self._worker.submit(self.map, kf, origin)
        else:
            out = self.mapper.process(self.map, kf, origin)
            frame.T_wc = kf.T_wc.copy()
            frame.point_ids = kf.point_ids.copy()
            if origin is not None:  # tracks short of parallax go on from their old keyframe
                keep = out["track_keep"][tracks.snapped] & (kf.point_ids[tracks.snapped] < 0)
                kept = tracks.subset(keep)
        self._start_tracks(frame, kf, kept)
        self._ref_kf = kf
        self._last_kf_id = kf.id
        self._last_kf_index = frame.index
        if self._worker is None:
            self._try_align(frame)

    def _keyframe_prior(self, kf: KeyFrame) -> np.ndarray | None:
        """The depth network's metres at kf's features from this frame's image (0 outside
        [depth_min, depth_max]); None without a scale prior (scale_prior_*)."""
        if not self._scale_prior or self._image is None or self._depth_prior is None:
            return None
        depth = self._depth_prior(as_rgb(self._image))
        return self._in_depth_range(depth_at(kf.features.uv, depth, (self.width, self.height)))

    # -- map alignment -----------------------------------------------------------------------
    def _try_align(self, frame: Frame) -> bool:
        """Place the current map in an earlier map's frame and scale (ORB-SLAM3's Atlas merge
        without the fusion of duplicate points): the new keyframe `frame` is relocalised in an
        earlier map (its align_keyframes keyframes sharing most descriptors, then
        `relocalize`); the features tied in both maps give the scale (median ratio of their
        depths in this camera), the two poses of the camera the rotation and translation.
        The whole current map, the frames posed in it and the tracking state are moved by
        that Sim3 and its frames report the earlier map's index. Returns True if aligned; a
        no-op for a map already aligned (or the first) and one of fewer than 2 keyframes.
        With a mapping thread (slam.threads) the caller tries it only while the thread is
        idle, before the keyframe is handed to it (waiting here would deadlock on the map's
        lock, and a BA it runs would write back unmoved poses)."""
        if self._aligned or len(self.map.keyframes) < 2:
            return False
        cfg = self.cfg
        for old, index in reversed(self._old_maps):
            probe = Frame(frame.index, frame.timestamp, frame.features,
                          np.full(len(frame.features), -1, np.int64), np.eye(4))
            cand = align_candidates(old, frame.features.desc, cfg.align_keyframes,
                                    cfg.triangulation_threshold)
            if not cand or relocalize(probe, old, self.K, cfg, self.opt, cand) is None:
                continue
            both = np.flatnonzero((frame.point_ids >= 0) & (probe.point_ids >= 0))
            if both.size < cfg.align_min_common:
                continue
            z_new = project(frame.T_wc, self.map.xyz[frame.point_ids[both]], self.K)[1]
            z_old = project(probe.T_wc, old.xyz[probe.point_ids[both]], self.K)[1]
            front = (z_new > 0) & (z_old > 0)
            if front.sum() < cfg.align_min_common:
                continue
            ratio = z_old[front] / z_new[front]
            scale = float(np.median(ratio))
            spread = float(np.median(np.abs(ratio / scale - 1.0)))
            if self.map.keyframes[min(self.map.keyframes)].depth is not None:
                # pRGBD: both maps have the depth's scale (and a new map's points keep coming
                # from depth in it), so the alignment is rigid
                spread = float(np.median(np.abs(ratio - 1.0)))
                scale = 1.0
            if not np.isfinite(scale) or scale <= 0 or spread > cfg.align_max_scale_spread:
                continue
            R = probe.T_wc[:3, :3] @ frame.T_wc[:3, :3].T
            t = probe.T_wc[:3, 3] - scale * R @ frame.T_wc[:3, 3]
            self._apply_sim3(scale, R, t, frame)
            if self._alignment is not None:  # a placement by motion, replaced by this one
                self._alignment["replaced"] = True
            self._alignment = dict(frame=frame.index, to_map=index, scale=scale,
                                   kind="relocalisation", common=int(front.sum()),
                                   scale_spread=spread, dropped=False)
            self.alignments.append(self._alignment)
            for i in range(len(self._frame_map)):
                if self._in_current_map(i):
                    self._frame_map[i] = index
            self._map_index = index
            self._aligned = True
            return True
        return False

    def _apply_sim3(self, scale: float, R: np.ndarray, t: np.ndarray, frame: Frame) -> None:
        """Move the current map and everything posed in it by X -> scale * R @ X + t."""
        def move(T_wc: np.ndarray) -> np.ndarray:
            out = T_wc.copy()
            out[:3, :3] = R @ T_wc[:3, :3]
            out[:3, 3] = scale * R @ T_wc[:3, 3] + t
            return out

        mine = self._in_current_map
        for kf in self.map.keyframes.values():
            kf.T_wc = move(kf.T_wc)
        n = self.map.size
        self.map.xyz[:n] = scale * self.map.xyz[:n] @ R.T + t
        self.map.prior_ratios = [scale * r for r in self.map.prior_ratios]
        for i, (ts, st, kf_id, T_rc) in enumerate(self._frames):
            if mine(i):
                T_rc = T_rc.copy()
                T_rc[:3, 3] *= scale
                self._frames[i] = (ts, st, kf_id, T_rc)
        # late points of this map, and the points track() returned in it before (handed over
        # again as late), rescaled; a frame's late points take precedence over its returned ones
        for i, (ts, fp) in {**self._unaligned_points, **self._late_points}.items():
            if mine(i):
                self._late_points[i] = (ts, dataclasses.replace(fp, depth=fp.depth * scale))
        self._unaligned_points = {}
        posed = {id(f): f for f in self._recent if mine(f.index)}
        for f in (self._last, frame):
            if f is not None:
                posed[id(f)] = f
        for f in posed.values():
            f.T_wc = move(f.T_wc)
        if self._velocity is not None:
            self._velocity = self._velocity.copy()
            self._velocity[:3, 3] *= scale
        self._last_good_T = move(self._last_good_T)

    def _in_current_map(self, i: int) -> bool:
        """Frame i is posed in the current map: relative to one of its keyframes. Frames of
        earlier maps hold world poses (keyframe -1, `_reset_map`) and may carry the same map
        index, the one a placement gave the current map."""
        return i < len(self._frames) and self._frames[i][2] >= 0 \
            and self._frame_map[i] == self._map_index

    def _start_tracks(self, frame: Frame, kf: KeyFrame, kept: FlowTracks | None = None) -> None:
        if self.cfg.flow_prior and self.cfg.track_triangulation:
            self._tracks = start_tracks(kf, frame.n_detected, kept)

    def _finish(self, frame: Frame, gray: np.ndarray, t: float) -> None:
        """Velocity, reference-relative pose and the previous-frame state for the next call."""
        if self.state == TrackingState.OK:
            self._bridge = None  # relocalised (a new map took it in _initialize)
            if self._last is not None and self._frames and self._frames[-1][1] == TrackingState.OK:
                self._velocity = np.linalg.inv(self._last.T_wc) @ frame.T_wc
            self._last_good_T = frame.T_wc.copy()
            ref = self._ref_kf
            self._frames.append((t, self.state, ref.id, np.linalg.inv(ref.T_wc) @ frame.T_wc))
            self._frame_map.append(self._map_index)
            self._observe(frame)
            self._last = frame
        else:
            self._velocity = None
            self._frames.append((t, self.state, -1, self._last_good_T.copy()))
            self._frame_map.append(-1)
        self._prev_gray = gray
        self._prev_image, self._image = self._image, None
        if self.cfg.final_alignment:
            self._keep_image(frame.index, gray)
        self._last_t = t
        self._index += 1
        if self._recent.maxlen:
            self._recent.append(frame)

    def _result(self, frame: Frame, n: int) -> TrackResult:
        if self.state != TrackingState.OK:
            return TrackResult(self.state, self._last_good_T.copy(), 0, _empty_points())
        points = self._frame_points(frame)
        if not self._aligned:
            self._unaligned_points[frame.index] = (frame.timestamp, points)
        return TrackResult(self.state, frame.T_wc.copy(), n, points)

    def _frame_points(self, frame: Frame) -> FramePoints:
        """The frame's own tied points seen by enough keyframes and reprojecting within bound."""
        f = frame.tied()
        return self._filter_points(self.map, frame.T_wc, frame.point_ids[f],
                                   frame.features.uv[f])

    def _filter_points(self, mp: Map, T_wc: np.ndarray, pid: np.ndarray, obs_uv: np.ndarray,
                       depth_error: dict[int, float] | None = None) -> FramePoints:
        """Points pid of map mp observed at obs_uv by a camera at T_wc, filtered for refinement
        (paper Sec. 4.1): valid, seen by >= refine_min_keyframes keyframes, reprojecting within
        refine_max_error_px, in front and within refine_max_depth_ratio of the median depth,
        and with a predicted relative depth error (`point_depth_error`; depth_error: a cache of
        it by point id) within refine_max_depth_error."""
        live = mp.valid[pid]
        pid, obs_uv = pid[live], obs_uv[live]
        n_kf = np.array([len(mp.obs[p]) for p in pid], np.int64)
        uv, z = project(T_wc, mp.xyz[pid], self.K)
        err = np.linalg.norm(uv - obs_uv, axis=1)
        keep = (n_kf >= self.cfg.refine_min_keyframes) & (err < self.cfg.refine_max_error_px) \
            & (z > 0)
        if self.cfg.refine_max_depth_error > 0 and keep.any():
            depth_error = {} if depth_error is None else depth_error
            cand = pid[keep].tolist()
            todo = [p for p in cand if p not in depth_error]
            if todo:
                depth_error.update(zip(todo, point_depth_error(
                    mp, np.array(todo, np.int64), self.K,
                    self.cfg.refine_min_residual_px).tolist(), strict=True))
            keep[np.flatnonzero(keep)] = \
                np.array([depth_error[p] for p in cand]) <= self.cfg.refine_max_depth_error
        if self.cfg.refine_max_depth_ratio > 0 and keep.any():
            keep &= z <= self.cfg.refine_max_depth_ratio * np.median(z[keep])
        return FramePoints(pid[keep], obs_uv[keep].astype(np.float32), z[keep].astype(np.float32))

    def final_frame_points(self) -> list[tuple[float, FramePoints]]:
        """(timestamp, points) of every frame tracked in the end, filtered as `_frame_points`
        but against the map as it is now: each frame's observations (its tied features, kept
        when it was tracked) with the keyframe counts, point positions and frame pose after
        the last BA. A point seen by fewer than refine_min_keyframes keyframes when the frame
        came may have more now, so early frames get points that tracking could not give them
        (an offline run's map points for refinement; slam.refine_points final)."""
        self.flush()
        out, depth_error = [], {}
        for i, (t, st, kf, T_rc) in enumerate(self._frames):
            rec = self._observed.get(i)
            if st != TrackingState.OK or rec is None or self._frame_map[i] < 0:
                continue
            mp, pid, uv = rec
            out.append((t, self._filter_points(mp, self._world_pose(kf, T_rc), pid, uv,
                                               depth_error.setdefault(id(mp), {}))))
        return out

    def _observe(self, frame: Frame) -> None:
        """Keep what the tracked frame observes for `final_frame_points`."""
        f = frame.tied()
        self._observed[frame.index] = (self.map, frame.point_ids[f].copy(),
                                       frame.features.uv[f].copy())
