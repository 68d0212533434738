"""Shared fixtures: analytic views of a textured plane with exact depth and pose.

Hypothesis runs derandomized (the same examples on every machine and every run) unless
GR_JAX_HYPOTHESIS_PROFILE=explore asks for fresh random examples.
"""

import os

import numpy as np
import pytest
from hypothesis import settings

from gr_jax.geometry.camera import Intrinsics

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True, database=None)
settings.register_profile("explore", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("GR_JAX_HYPOTHESIS_PROFILE", "ci"))


def look_pose(position, yaw=0.0, pitch=0.0) -> np.ndarray:
    """T_wc for a camera at `position`, rotated by yaw (about y) then pitch (about x)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    T = np.eye(4)
    T[:3, :3] = Ry @ Rx
    T[:3, 3] = position
    return T


def texture(X, Y):
    """Smooth analytic albedo on the plane (band-limited so bilinear sampling is accurate)."""
    r = 0.5 + 0.2 * np.sin(2.1 * X) * np.cos(1.7 * Y) + 0.25 * np.sin(9.0 * X + 4.0 * Y)
    g = 0.5 + 0.3 * np.cos(6.1 * X - 7.7 * Y)
    b = 0.5 + 0.3 * np.sin(1.5 * Y)
    return np.stack([r, g, b], -1)


def render_plane(T_wc, intr: Intrinsics, n=(0.0, 0.0, -1.0), d=4.0):
    """RGB and z-depth of the world plane n.X + d = 0 (default z = 4) seen from T_wc."""
    n = np.asarray(n, np.float64)
    H, W = intr.height, intr.width
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    K = np.asarray(intr.K, np.float64)
    rays_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    R, o = T_wc[:3, :3], T_wc[:3, 3]
    rays_w = rays_c @ R.T
    lam = -(n @ o + d) / (rays_w @ n)
    Xw = o + lam[..., None] * rays_w
    depth = lam  # rays_c has unit z, so the ray parameter is the z-depth
    rgb = texture(Xw[..., 0], Xw[..., 1])
    return rgb.astype(np.float32), depth.astype(np.float32)


@pytest.fixture
def intr():
    return Intrinsics.create(60.0, 60.0, 31.5, 23.5, 64, 48)


@pytest.fixture
def plane_pair(intr):
    """Target and source views of a tilted textured plane, with T_src_tgt."""
    n = np.array([0.2, -0.1, -1.0])
    n /= np.linalg.norm(n)
    T_w_tgt = look_pose([0.0, 0.0, 0.0])
    T_w_src = look_pose([0.25, -0.1, 0.15], yaw=0.06, pitch=-0.04)
    rgb_t, d_t = render_plane(T_w_tgt, intr, n)
    rgb_s, d_s = render_plane(T_w_src, intr, n)
    T_src_tgt = np.linalg.inv(T_w_src) @ T_w_tgt
    return dict(rgb_t=rgb_t, d_t=d_t, rgb_s=rgb_s, d_s=d_s, T_src_tgt=T_src_tgt.astype(np.float32))


@pytest.fixture
def plane_snippet(intr):
    """A target view and two source views (left/right) of the tilted plane."""
    n = np.array([0.2, -0.1, -1.0])
    n /= np.linalg.norm(n)
    T_w_tgt = look_pose([0.0, 0.0, 0.0])
    poses = [look_pose([0.2, -0.05, 0.1], yaw=0.05), look_pose([-0.2, 0.05, -0.1], yaw=-0.05)]
    rgb_t, d_t = render_plane(T_w_tgt, intr, n)
    views = [render_plane(T, intr, n) for T in poses]
    T_src_tgt = np.stack([np.linalg.inv(T) @ T_w_tgt for T in poses]).astype(np.float32)
    return dict(rgb_t=rgb_t, d_t=d_t, rgb_s=np.stack([v[0] for v in views]),
                d_s=np.stack([v[1] for v in views]), T_src_tgt=T_src_tgt)


@pytest.fixture(scope="session")
def plane_tools():
    """The analytic plane helpers, for tests that build their own views."""
    return look_pose, render_plane
