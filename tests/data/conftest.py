"""Fixtures for the format tests: random in-memory sequences and an analytic trajectory."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from gr_jax.data.sequence import InMemorySequence
from gr_jax.geometry.camera import Intrinsics


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """[n, 4, 4] random rigid transforms with translations of a few metres."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_matrix()
    T[:, :3, 3] = rng.uniform(-3.0, 3.0, (n, 3))
    return T


def analytic_pose(t: np.ndarray) -> np.ndarray:
    """[N, 4, 4] motion that linear + SLERP interpolation reproduces exactly.

    Constant rate about a fixed axis after a fixed tilt, and linear translation.
    """
    t = np.asarray(t, np.float64)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R = Rotation.from_rotvec(0.7 * (t - 100.0)[:, None] * axis) * Rotation.from_rotvec(
        [0.2, 0.1, -0.3])
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, :3, :3] = R.as_matrix()
    T[:, :3, 3] = np.array([0.5, -0.2, 1.0]) + (t - 100.0)[:, None] * np.array([0.4, 0.1, -0.2])
    return T


def make_sequence(n=5, W=32, H=24, seed=0, depth=True, imu=False, mesh=False, T_cam_imu=None):
    """InMemorySequence with random images, depth (some invalid), poses and optional IMU/mesh."""
    rng = np.random.default_rng(seed)
    t = 10.0 + np.arange(n) / 30.0
    rgb = rng.uniform(0, 1, (n, H, W, 3)).astype(np.float32)
    d = None
    if depth:
        d = rng.uniform(0.3, 8.0, (n, H, W)).astype(np.float32)
        d[:, 0, :5] = 0.0
        d[:, 1, :2] = np.nan
    imu_arr = None
    if imu:
        ti = np.arange(t[0] - 0.0975, t[-1], 1.0 / 200.0)  # never on a frame stamp
        imu_arr = np.concatenate([ti[:, None], rng.normal(0, 1, (len(ti), 6))], axis=1)
    intr = Intrinsics.create(40.5, 41.25, 15.75, 11.5, W, H)
    return InMemorySequence(
        "rand", intr, t, rgb, depth=d, poses=random_poses(rng, n), imu=imu_arr,
        T_cam_imu=T_cam_imu, mesh=trimesh.creation.box((4.0, 3.0, 2.5)) if mesh else None)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def make_seq():
    """Factory fixture for `make_sequence`."""
    return make_sequence


@pytest.fixture
def analytic():
    """Factory fixture for `analytic_pose`."""
    return analytic_pose
