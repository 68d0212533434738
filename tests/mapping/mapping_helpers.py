"""Helpers shared by the mapping tests (a module with a unique name: `from conftest import`
resolves to whichever conftest was imported last)."""

import numpy as np

from gr_jax.mapping import testing as box


def plane_frame(W=32, H=24, z=2.0):
    """Fronto-parallel wall at depth z, camera at the origin looking down +z: (depth, rgb, T, K)."""
    K = box.intrinsics(W, H)
    depth = np.full((H, W), z, np.float32)
    rgb = np.full((H, W, 3), 0.25, np.float32)
    return depth, rgb, np.eye(4), K
