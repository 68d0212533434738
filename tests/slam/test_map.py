"""Map bookkeeping: the batched descriptor update picks what ORB-SLAM's per-point rule picks."""

import numpy as np

from gr_jax.slam.frontend import Features
from gr_jax.slam.map import Map
from gr_jax.slam.matching import hamming_matrix


def test_batched_descriptor_update_equals_the_per_point_one():
    rng = np.random.default_rng(0)
    n_kf, n_feat = 6, 40
    mp = Map()
    base = rng.integers(0, 256, (n_feat, 32), dtype=np.uint8)
    for k in range(n_kf):
        flips = rng.random((n_feat, 32)) < 0.15  # each view perturbs the descriptor
        desc = np.where(flips, rng.integers(0, 256, (n_feat, 32), dtype=np.uint8), base)
        feats = Features(rng.uniform(0, 300, (n_feat, 2)).astype(np.float32),
                         np.zeros(n_feat, np.int32), desc.astype(np.uint8))
        mp.add_keyframe(k, 0.1 * k, np.eye(4), feats, np.full(n_feat, -1))
    ids = mp.add_points(rng.standard_normal((n_feat, 3)), mp.keyframes[0], np.arange(n_feat))
    for pid in ids:  # 1 to 6 observations per point; duplicated descriptors make ties
        for k in range(1, 1 + int(pid) % n_kf):
            mp.add_observation(int(pid), mp.keyframes[k], int(pid))
    mp.keyframes[1].features.desc[3] = mp.keyframes[0].features.desc[3]
    expected = []
    for pid in ids:  # ORB-SLAM's rule one point at a time: least median distance, first on ties
        d = np.stack([mp.keyframes[k].features.desc[f] for k, f in mp.obs[pid].items()])
        expected.append(d[int(np.argmin(np.median(hamming_matrix(d, d), axis=1)))]
                        if len(d) >= 2 else mp.desc[pid].copy())
    mp.update_descriptors(ids)
    np.testing.assert_array_equal(mp.desc[ids], np.stack(expected))
    assert len({len(mp.obs[p]) for p in ids}) > 3
