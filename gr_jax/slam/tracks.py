"""Flow tracks for triangulation: untied keyframe features followed frame to frame by flow.

ORB-SLAM makes new points only from descriptor matches along epipolar lines between
keyframes, and under motion blur those matches fail while the map's points leave the view.
Here every untied ORB detection of a keyframe is followed by the dense flow (forward-backward
checked), snapped to a detection within `flow_radius` of the feature's level where one matches
by descriptor, else kept where the flow puts it if its patch still correlates (ZNCC); at a
keyframe with too few tied points, each live track is triangulated between its origin keyframe
and the new one (`LocalMapper.triangulate_tracks`). The tracks are kept apart from the frames'
features, so tracking itself is unchanged until a track becomes a point.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gr_jax.flow.base import sample_flow
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.frontend import Features, flow_associate, patch_zncc
from gr_jax.slam.map import KeyFrame


@dataclasses.dataclass
class FlowTracks:
    """T tracks: origin keyframe id kf [T] and feature index feat [T], the descriptor and level
    of the origin feature, the current position uv [T, 2] and the detection of the current
    frame it snapped to, snapped [T] (-1: none, the position is the flow's)."""

    kf: np.ndarray
    feat: np.ndarray
    desc: np.ndarray
    octave: np.ndarray
    uv: np.ndarray
    snapped: np.ndarray

    def __len__(self) -> int:
        return len(self.kf)

    def subset(self, keep: np.ndarray) -> FlowTracks:
        return FlowTracks(*(a[keep] for a in dataclasses.astuple(self)))


def start_tracks(kf: KeyFrame, n_detected: int, kept: FlowTracks | None = None) -> FlowTracks:
    """Tracks from kf's untied ORB detections (features[:n_detected]), after the `kept` tracks
    that go on from older keyframes (their current feature in kf is `snapped`)."""
    f = np.flatnonzero(kf.point_ids[:n_detected] < 0)
    if kept is not None and len(kept):
        f = np.setdiff1d(f, kept.snapped)
    F = kf.features
    new = FlowTracks(np.full(f.size, kf.id, np.int64), f.astype(np.int64), F.desc[f],
                     F.octave[f], F.uv[f].astype(np.float32), f.astype(np.int64))
    if kept is None or not len(kept):
        return new
    return FlowTracks(*(np.concatenate([a, b]) for a, b in
                        zip(dataclasses.astuple(kept), dataclasses.astuple(new), strict=True)))


def follow_tracks(tracks: FlowTracks, flow: np.ndarray, reliable: np.ndarray, cur: Features,
                  cfg: SlamConfig, images: tuple[np.ndarray, np.ndarray]) -> FlowTracks:
    """The tracks that survive one frame of flow, moved into cur (nothing is added to cur)."""
    if not len(tracks):
        return tracks
    assoc = flow_associate(tracks.uv, tracks.desc, tracks.octave, flow, reliable, cur, cfg,
                           carry=False)
    target = (tracks.uv + sample_flow(flow, tracks.uv)).astype(np.float32)
    snap = assoc.valid & (assoc.cur >= 0)
    alive = snap.copy()
    loose = np.flatnonzero(assoc.valid & ~snap)
    if loose.size:
        alive[loose] = patch_zncc(images[0], images[1], tracks.uv[loose], target[loose]) \
            >= cfg.carry_min_zncc
    uv = target.copy()
    uv[snap] = cur.uv[assoc.cur[snap]]
    out = dataclasses.replace(tracks, uv=uv.astype(np.float32),
                              snapped=np.where(snap, assoc.cur, -1))
    return out.subset(alive)


def track_endpoints(tracks: FlowTracks, features: Features, point_ids: np.ndarray
                    ) -> tuple[FlowTracks, np.ndarray]:
    """Give each track a feature of the new keyframe's frame: the untied detection it snapped
    to, else a feature appended at its position with the origin's descriptor (point_ids must
    be grown by the caller). Tracks on a tied detection are dropped. Returns (tracks with
    snapped set to their feature, origin [N, 2] over the grown features: keyframe id and
    feature index of each feature's track, -1 elsewhere)."""
    s = tracks.snapped
    tracks = tracks.subset((s < 0) | (point_ids[np.maximum(s, 0)] < 0))
    loose = np.flatnonzero(tracks.snapped < 0)
    snapped = tracks.snapped.copy()
    if loose.size:
        snapped[loose] = features.append(tracks.uv[loose], tracks.octave[loose],
                                         tracks.desc[loose])
    tracks = dataclasses.replace(tracks, snapped=snapped)
    origin = np.full((len(features), 2), -1, np.int64)
    origin[snapped, 0] = tracks.kf
    origin[snapped, 1] = tracks.feat
    return tracks, origin
