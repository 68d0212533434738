"""IMU synthesis from a trajectory's derivatives: gyro and accelerometer in the body frame,
with gravity, white noise and bias random walks at EuRoC's (ADIS16448) densities.

Rows are `[t, gyro xyz (rad/s), accel xyz (m/s^2)]`; the accelerometer measures specific force
R_wb^T (a_w - g_w) with g_w = (0, 0, -GRAVITY). Continuous densities sigma become discrete
sigma / sqrt(dt) (white) and sigma * sqrt(dt) per step (bias walk), as in Kalibr's model.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from gr_jax.data.synthetic.trajectories import Trajectory

GRAVITY = 9.81
IMU_RATE = 200.0


@dataclasses.dataclass(frozen=True)
class ImuNoise:
    """Continuous-time noise densities and initial-bias spreads."""

    gyro_noise: float = 1.6968e-4  # rad / s / sqrt(Hz)
    gyro_walk: float = 1.9393e-5  # rad / s^2 / sqrt(Hz)
    accel_noise: float = 2.0e-3  # m / s^2 / sqrt(Hz)
    accel_walk: float = 3.0e-3  # m / s^3 / sqrt(Hz)
    gyro_bias0: float = 3e-3  # rad / s, std of the initial bias
    accel_bias0: float = 3e-2  # m / s^2


EUROC_NOISE = ImuNoise()


def body_states(traj: Trajectory, T_cam_imu: np.ndarray, t: np.ndarray, h: float = 1e-3):
    """Body (IMU) pose, velocity and true readings at times t [N] by central differences.

    Returns (T_wb [N, 4, 4], v_w [N, 3], gyro [N, 3], accel [N, 3]).
    """
    t = np.asarray(t, np.float64)
    T = traj.poses(np.concatenate([t - h, t, t + h])) @ T_cam_imu
    T_m, T_0, T_p = np.split(T, 3)
    R_m, R_0, R_p = T_m[:, :3, :3], T_0[:, :3, :3], T_p[:, :3, :3]
    p_m, p_0, p_p = T_m[:, :3, 3], T_0[:, :3, 3], T_p[:, :3, 3]
    gyro = Rotation.from_matrix(np.swapaxes(R_m, 1, 2) @ R_p).as_rotvec() / (2 * h)
    vel = (p_p - p_m) / (2 * h)
    acc_w = (p_p - 2 * p_0 + p_m) / h**2
    g = np.array([0.0, 0.0, -GRAVITY])
    accel = np.einsum("nji,nj->ni", R_0, acc_w - g)
    return T_0, vel, gyro, accel


def synthesize_imu(traj: Trajectory, T_cam_imu: np.ndarray, t0: float, t1: float,
                   rng: np.random.Generator, noise: ImuNoise | None = EUROC_NOISE,
                   rate: float = IMU_RATE) -> tuple[np.ndarray, np.ndarray]:
    """IMU rows [M, 7] on the grid t0, t0 + 1/rate, ... <= t1, and true biases [M, 6]."""
    t = t0 + np.arange(int(np.floor((t1 - t0) * rate + 1e-9)) + 1) / rate
    _, _, gyro, accel = body_states(traj, T_cam_imu, t)
    bias = np.zeros((len(t), 6))
    if noise is not None:
        dt = 1.0 / rate
        walk = np.array([noise.gyro_walk] * 3 + [noise.accel_walk] * 3) * np.sqrt(dt)
        white = np.array([noise.gyro_noise] * 3 + [noise.accel_noise] * 3) / np.sqrt(dt)
        b0 = rng.normal(0, 1, 6) * np.array([noise.gyro_bias0] * 3 + [noise.accel_bias0] * 3)
        bias = b0 + np.cumsum(rng.normal(0, 1, (len(t), 6)) * walk, axis=0)
        meas = np.concatenate([gyro, accel], 1) + bias + rng.normal(0, 1, (len(t), 6)) * white
        gyro, accel = meas[:, :3], meas[:, 3:]
    return np.concatenate([t[:, None], gyro, accel], axis=1), bias


def integrate_imu(imu: np.ndarray, T_wb0: np.ndarray, v0: np.ndarray,
                  bias: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Dead-reckon body poses [M, 4, 4] and velocities [M, 3] from rows [M, 7] (trapezoidal)."""
    meas = imu[:, 1:] - (0.0 if bias is None else bias)
    g = np.array([0.0, 0.0, -GRAVITY])
    R, p, v = T_wb0[:3, :3].copy(), T_wb0[:3, 3].copy(), np.asarray(v0, np.float64).copy()
    Ts, vs = [], []
    for k in range(len(imu)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        Ts.append(T)
        vs.append(v.copy())
        if k + 1 == len(imu):
            break
        dt = imu[k + 1, 0] - imu[k, 0]
        w = 0.5 * (meas[k, :3] + meas[k + 1, :3])
        R_next = R @ Rotation.from_rotvec(w * dt).as_matrix()
        a0 = R @ meas[k, 3:] + g
        a1 = R_next @ meas[k + 1, 3:] + g
        p = p + v * dt + (2 * a0 + a1) * dt**2 / 6
        v = v + 0.5 * (a0 + a1) * dt
        R = R_next
    return np.asarray(Ts), np.asarray(vs)
