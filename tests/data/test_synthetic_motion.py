"""Trajectories (clearance, holds, real MAV motion) and IMU synthesis (integrates back, noise)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gr_jax.data.synthetic import make_scene
from gr_jax.data.synthetic import motions as M
from gr_jax.data.synthetic.imu import (
    EUROC_NOISE,
    GRAVITY,
    body_states,
    integrate_imu,
    synthesize_imu,
)
from gr_jax.data.synthetic.primitives import scene_clearance
from gr_jax.data.synthetic.trajectories import Trajectory, look_at, warp_time


@pytest.fixture(scope="module")
def scene():
    return make_scene(3)


def _speeds(traj, t):
    T = traj.poses(t)
    dt = np.diff(t)[:, None]
    v = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1) / dt[:, 0]
    rel = np.swapaxes(T[:-1, :3, :3], 1, 2) @ T[1:, :3, :3]
    w = np.linalg.norm(Rotation.from_matrix(rel).as_rotvec(), axis=1) / dt[:, 0]
    return v, w


@pytest.mark.parametrize("kind", ["handheld", "fast", "mav"])
def test_paths_keep_clear_of_every_surface(scene, kind):
    rng = np.random.default_rng(5)
    traj = {"handheld": lambda: M.handheld_trajectory(rng, scene, 12.0),
            "fast": lambda: M.fast_trajectory(rng, scene, 8.0),
            "mav": lambda: M.mav_trajectory(rng, scene, 15.0, 50.0)}[kind]()
    p = traj.poses(np.arange(0.0, traj.duration, 0.01))[:, :3, 3]
    assert scene_clearance(scene, p).min() > 0.25
    assert np.all(p > 0) and np.all(p < np.asarray(scene.room))


def test_holds_are_exactly_static_or_pure_rotation(scene):
    rng = np.random.default_rng(0)
    rot = M.handheld_trajectory(rng, scene, 10.0, pos_holds=[(2.0, 6.0)])
    static = M.handheld_trajectory(rng, scene, 10.0, pos_holds=[(2.0, 6.0)],
                                   rot_holds=[(2.0, 6.0)])
    inside = np.linspace(2.5, 5.5, 60)
    v, w = _speeds(rot, inside)
    assert v.max() < 1e-9 and w.mean() > 0.05
    v, w = _speeds(static, inside)
    assert v.max() < 1e-9 and w.max() < 1e-9
    v, w = _speeds(static, np.linspace(7.0, 9.5, 60))
    assert v.mean() > 0.05


def test_warp_time_is_monotone_and_smooth():
    t = np.linspace(0, 10, 20001)
    s = warp_time(t, ((2.0, 5.0),), 0.5)
    v = np.gradient(s, t)
    assert np.all(v >= -1e-9) and np.all(v <= 1 + 1e-9)
    assert np.abs(np.gradient(v, t)).max() < 5.0  # continuous velocity: bounded acceleration
    assert np.isclose(s[-1], 10.0 - 2.5)


def test_mav_keeps_the_real_rotation_rates(scene):
    rows = M.load_mh04()
    m = (rows[:, 0] >= 50.0) & (rows[:, 0] <= 60.0)
    R = Rotation.from_quat(rows[m, 4:8])
    real = np.linalg.norm((R[:-1].inv() * R[1:]).as_rotvec(), axis=1) / np.diff(rows[m, 0])
    traj = M.mav_trajectory(np.random.default_rng(0), scene, 10.0, 50.0)
    _, w = _speeds(traj, rows[m, 0] - 50.0)
    np.testing.assert_allclose(w, real, rtol=0.02, atol=0.02)


def test_look_at_faces_target():
    R = look_at(np.zeros(3), np.array([2.0, 1.0, 0.5]), roll=0.0)
    np.testing.assert_allclose(R @ [0, 0, 1], np.array([2.0, 1.0, 0.5]) / np.sqrt(5.25))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert (R @ [0, 1, 0])[2] < 0  # image y (down) points down in the world


def test_noise_free_imu_integrates_back_to_the_trajectory(scene):
    traj = M.fast_trajectory(np.random.default_rng(2), scene, 6.0)
    imu, bias = synthesize_imu(traj, M.T_CAM_IMU, 1.0, 4.0, np.random.default_rng(0),
                               noise=None)
    assert np.allclose(np.diff(imu[:, 0]), 1 / 200.0) and np.all(bias == 0)
    T_wb, v, _, _ = body_states(traj, M.T_CAM_IMU, imu[:, 0])
    T_int, v_int = integrate_imu(imu, T_wb[0], v[0])
    assert np.linalg.norm(T_int[:, :3, 3] - T_wb[:, :3, 3], axis=1).max() < 5e-3
    dR = np.swapaxes(T_int[:, :3, :3], 1, 2) @ T_wb[:, :3, :3]
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(dR).as_rotvec(), axis=1)).max() < 0.05
    assert np.abs(v_int - v).max() < 5e-3


def test_imu_at_rest_measures_gravity_and_euroc_noise():
    R0 = np.stack([Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()] * 2)
    still = Trajectory(np.array([0.0, 100.0]), np.zeros((2, 3)), np.array([0.0, 100.0]), R0)
    imu, bias = synthesize_imu(still, np.eye(4), 0.0, 60.0, np.random.default_rng(1))
    clean, _ = synthesize_imu(still, np.eye(4), 0.0, 60.0, np.random.default_rng(1), noise=None)
    np.testing.assert_allclose(clean[:, 4:], np.tile(R0[0].T @ [0, 0, GRAVITY], (len(imu), 1)),
                               atol=1e-6)
    white = imu[:, 1:] - clean[:, 1:] - bias
    std = white.std(axis=0)
    expect = np.array([EUROC_NOISE.gyro_noise] * 3 + [EUROC_NOISE.accel_noise] * 3) * np.sqrt(200)
    np.testing.assert_allclose(std, expect, rtol=0.05)
    walk = np.diff(bias, axis=0).std(axis=0)
    expect = np.array([EUROC_NOISE.gyro_walk] * 3 + [EUROC_NOISE.accel_walk] * 3) / np.sqrt(200)
    np.testing.assert_allclose(walk, expect, rtol=0.05)


def test_trajectories_are_deterministic(scene):
    a = M.handheld_trajectory(np.random.default_rng(9), scene, 5.0).poses(np.arange(0, 5, 0.1))
    b = M.handheld_trajectory(np.random.default_rng(9), scene, 5.0).poses(np.arange(0, 5, 0.1))
    assert np.array_equal(a, b)
