"""Flow tracks for triangulation: following untied detections, and their keyframe ends."""

import numpy as np

from gr_jax.flow import checked_flow, make_flow
from gr_jax.geometry.camera import intrinsics_numpy
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.frontend import Features, OrbExtractor
from gr_jax.slam.map import Map
from gr_jax.slam.tracks import follow_tracks, start_tracks, track_endpoints


def _reproject(clip, i, j, uv):
    """Pixels uv of frame i moved to frame j through the true depth and poses."""
    K = intrinsics_numpy(clip.intrinsics)
    depth = np.asarray(clip[i].depth, np.float64)
    r = np.rint(uv).astype(int)
    z = depth[r[:, 1], r[:, 0]]
    Xc = np.concatenate([uv, np.ones((len(uv), 1))], 1) @ np.linalg.inv(K).T * z[:, None]
    Ti, Tj = (np.asarray(clip.gt_poses[k], np.float64) for k in (i, j))
    T = np.linalg.inv(Tj) @ Ti
    p = Xc @ T[:3, :3].T + T[:3, 3]
    return p[:, :2] / p[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


def test_tracks_follow_the_true_motion_over_several_frames(handheld_clip, handheld_gray):
    cfg = SlamConfig()
    orb, flow = OrbExtractor(cfg), make_flow()
    first = orb(handheld_gray[10])
    kf = Map().add_keyframe(10, 0.0, np.eye(4), first, np.full(len(first), -1))
    kf.point_ids[:100] = 7  # tied detections start no track
    tracks = start_tracks(kf, len(first))
    assert len(tracks) == len(first) - 100 and np.all(tracks.feat >= 100)
    for i in range(11, 16):
        F, ok = checked_flow(flow, handheld_gray[i - 1], handheld_gray[i], 1.0)
        cur = orb(handheld_gray[i])
        n = len(cur)
        tracks = follow_tracks(tracks, F, ok, cur, cfg, (handheld_gray[i - 1], handheld_gray[i]))
        assert len(cur) == n  # nothing was added to the frame
        snap = tracks.snapped >= 0
        np.testing.assert_array_equal(tracks.uv[snap], cur.uv[tracks.snapped[snap]])
    assert len(tracks) > 0.4 * (len(first) - 100) and (tracks.snapped >= 0).mean() > 0.3
    err = np.linalg.norm(tracks.uv - _reproject(handheld_clip, 10, 15, first.uv[tracks.feat]),
                         axis=1)
    assert np.median(err) < 1.2 and np.mean(err < 3.0) > 0.93, np.percentile(err, [50, 95])


def test_track_ends_become_keyframe_features_with_their_origin():
    rng = np.random.default_rng(0)
    mp = Map()
    f0 = Features(rng.uniform(0, 300, (6, 2)).astype(np.float32), np.arange(6, dtype=np.int32),
                  rng.integers(0, 256, (6, 32), dtype=np.uint8))
    kf = mp.add_keyframe(0, 0.0, np.eye(4), f0, np.full(6, -1))
    tracks = start_tracks(kf, 6)
    cur = Features(rng.uniform(0, 300, (4, 2)).astype(np.float32), np.zeros(4, np.int32),
                   rng.integers(0, 256, (4, 32), dtype=np.uint8))
    point_ids = np.array([-1, 5, -1, -1])
    tracks.snapped = np.array([0, 1, -1, -1, 3, -1])  # track 1 sits on a tied detection
    tracks.uv[[2, 3, 5]] = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
    ends, origin = track_endpoints(tracks, cur, point_ids)
    assert len(cur) == 7 and list(ends.feat) == [0, 2, 3, 4, 5]
    np.testing.assert_array_equal(cur.uv[4:], [[1, 2], [3, 4], [5, 6]])
    np.testing.assert_array_equal(cur.desc[4:], f0.desc[[2, 3, 5]])  # the origin descriptor
    np.testing.assert_array_equal(cur.octave[4:], [2, 3, 5])
    np.testing.assert_array_equal(origin, [[0, 0], [-1, -1], [-1, -1], [0, 4], [0, 2], [0, 3],
                                           [0, 5]])
