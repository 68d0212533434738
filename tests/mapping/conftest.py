"""Fixtures for the mapping tests: a small rendered clip of the analytic box room."""

import numpy as np
import pytest

from gr_jax.mapping import testing as box


@pytest.fixture(scope="session")
def box_clip():
    """dict(scene, K [3, 3], poses [N, 4, 4], depths [N, H, W], rgbs [N, H, W, 3]) at 64x48."""
    scene = box.BoxRoom()
    W, H = 64, 48
    K = box.intrinsics(W, H)
    poses = box.orbit(scene, 8)
    frames = [box.render(scene, K, T, W, H) for T in poses]
    return dict(scene=scene, K=K, poses=poses, depths=np.stack([f[0] for f in frames]),
                rgbs=np.stack([f[1] for f in frames]))
