"""Motion generators: hand-held, fast, real MAV (EuRoC MH_04), with static / pure-rotation holds.

Every generator returns a `Trajectory` whose camera centre keeps `margin` metres from every
surface of the scene (checked densely along the spline, retried otherwise).
"""

from __future__ import annotations

import functools
from importlib import resources

import numpy as np
from scipy.spatial.transform import Rotation

from gr_jax.data.synthetic.primitives import Scene, scene_clearance
from gr_jax.data.synthetic.trajectories import Shake, Trajectory, held_time, look_at

# EuRoC cam0 extrinsic T_BS (body/IMU <- camera); our synthetic rig uses the same one.
T_BS_EUROC = np.array([
    [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
    [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
    [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
    [0.0, 0.0, 0.0, 1.0],
])
T_CAM_IMU = np.linalg.inv(T_BS_EUROC)
MH04_ASSET = "euroc_MH_04_20hz.txt"


def path_is_clear(scene: Scene, positions: np.ndarray, margin: float) -> bool:
    """All positions [N, 3] at least `margin` from every surface (walls included)."""
    return bool(np.all(scene_clearance(scene, positions) >= margin))


def _clear_point(rng, scene, lo, hi, margin, tries: int = 500) -> np.ndarray:
    for _ in range(tries):
        p = rng.uniform(lo, hi)
        if path_is_clear(scene, p[None], margin):
            return p
    raise ValueError("scene: no free space for the camera (room too cluttered)")


def _free_box(scene: Scene, margin: float, z: tuple[float, float]):
    room = np.asarray(scene.room, np.float64)
    return np.array([margin, margin, z[0]]), np.array([room[0] - margin, room[1] - margin, z[1]])


def free_distance(scene: Scene, p: np.ndarray, d: np.ndarray, far: float = 4.0) -> np.ndarray:
    """Distance from p [3] along unit directions d [C, 3] to the first surface (capped at far),
    by sphere tracing the scene's distance field."""
    t = np.zeros(len(d))
    for _ in range(48):
        step = scene_clearance(scene, p[None] + t[:, None] * d)
        t = np.minimum(t + np.maximum(step, 0.01) * (step > 0.02), far)
    return t


def _keyframes(rng, scene, n, step, turn, margin, z, yaw_step, pitch):
    """Random walk of n camera centres and look rotations R_wc in the free space."""
    lo, hi = _free_box(scene, margin, z)
    p = [_clear_point(rng, scene, lo, hi, margin)]
    heading = rng.uniform(0, 2 * np.pi)
    for _ in range(n - 1):
        for attempt in range(60):
            h = heading + rng.normal(0, turn) + (np.pi if attempt >= 30 else 0.0)
            q = p[-1] + step * np.array([np.cos(h), np.sin(h), rng.normal(0, 0.25)])
            if np.all(q >= lo) and np.all(q <= hi) and path_is_clear(scene, q[None], margin):
                heading = h
                break
        else:
            q = _clear_point(rng, scene, lo, hi, margin)
        p.append(q)
    yaw = rng.uniform(0, 2 * np.pi)
    rots = []
    for q in p:
        # Look where the view is open (as people do): best of a few turns by free distance.
        cand = yaw + rng.normal(0, yaw_step, 12)
        pit = np.clip(rng.normal(*pitch, 12), -0.7, 0.2)
        d = np.stack([np.cos(cand) * np.cos(pit), np.sin(cand) * np.cos(pit), np.sin(pit)], 1)
        best = int(np.argmax(free_distance(scene, q, d) + rng.uniform(0, 0.5, 12)))
        yaw = cand[best]
        rots.append(look_at(q, q + d[best], rng.normal(0, 0.05)))
    return np.asarray(p), np.asarray(rots)


def handheld_trajectory(rng: np.random.Generator, scene: Scene, duration: float, *,
                        speed: float = 0.35, knot_dt: float = 1.2, turn_deg: float = 40.0,
                        yaw_deg: float = 30.0, margin: float = 0.35, shake: bool = True,
                        pos_holds=(), rot_holds=(), ramp: float = 0.4) -> Trajectory:
    """A hand-held walk through random look-at keyframes; holds freeze position / orientation."""
    pos_holds, rot_holds = tuple(map(tuple, pos_holds)), tuple(map(tuple, rot_holds))
    s_pos = duration - held_time(pos_holds, ramp)
    s_rot = duration - held_time(rot_holds, ramp)
    n_pos, n_rot = (max(int(np.ceil(s / knot_dt)) + 1, 3) for s in (s_pos, s_rot))
    for _ in range(40):
        p, R = _keyframes(rng, scene, max(n_pos, n_rot), speed * knot_dt, np.radians(turn_deg),
                          margin, (0.9, 1.7), np.radians(yaw_deg), (-0.2, 0.15))
        traj = Trajectory(np.linspace(0, s_pos, n_pos), p[:n_pos], np.linspace(0, s_rot, n_rot),
                          R[:n_rot], pos_holds, rot_holds, ramp,
                          Shake.random(rng) if shake else None)
        dense = traj.poses(np.arange(0.0, duration, 0.02))[:, :3, 3]
        if path_is_clear(scene, dense, 0.8 * margin):
            return traj
    raise ValueError("scene: could not fit a collision-free hand-held path")


def fast_trajectory(rng: np.random.Generator, scene: Scene, duration: float) -> Trajectory:
    """Fast hand-held motion: ~1 m/s, turns of ~1.2 rad/s on average."""
    return handheld_trajectory(rng, scene, duration, speed=1.0, knot_dt=0.5, turn_deg=50,
                               yaw_deg=35, margin=0.4)


@functools.lru_cache(maxsize=1)
def load_mh04() -> np.ndarray:
    """The packaged MH_04 body trajectory [N, 8]: t (from 0), position, quaternion xyzw."""
    path = resources.files("gr_jax") / "assets" / "trajectories" / MH04_ASSET
    rows = np.loadtxt(str(path), comments="#")
    rows[:, 0] -= rows[0, 0]
    return rows


def check_mav_window(start: float, duration: float) -> np.ndarray:
    """Rows [N] bool of MH_04 covering [start, start + duration] s; ValueError if it has none."""
    rows = load_mh04()
    m = (rows[:, 0] >= start - 0.1) & (rows[:, 0] <= start + duration + 0.1)
    if start < 0.1 or rows[m, 0].max(initial=0.0) < start + duration:
        raise ValueError(f"num_frames / start: MH_04 ({rows[-1, 0]:.0f} s) has no window "
                         f"[{start:.1f}, {start + duration:.1f}] s")
    return m


def mav_trajectory(rng: np.random.Generator, scene: Scene, duration: float, start: float,
                   margin: float = 0.4) -> Trajectory:
    """Real MAV motion, MH_04 seconds [start, start + duration] mapped to [0, duration], rotated,
    scaled and shifted into the room's free space. Time is not scaled: rotation rates are real."""
    rows = load_mh04()
    m = check_mav_window(start, duration)
    t = rows[m, 0] - start
    R_b = Rotation.from_quat(rows[m, 4:8])
    lo, hi = _free_box(scene, 1.0, (0.7, float(scene.room[2]) - 0.6))
    fits = []
    for angle in np.radians(np.arange(0, 180, 15)):
        Rz = Rotation.from_rotvec([0, 0, angle])
        q = Rz.apply(rows[m, 1:4])
        fits.append((float(np.min((hi - lo) / np.maximum(np.ptp(q, axis=0), 1e-6))), angle, q))
    scale, angle, q = max(fits, key=lambda f: f[0])
    Rz = Rotation.from_rotvec([0, 0, angle])
    scale = min(scale, 1.0)
    q = q - (q.min(0) + q.max(0)) / 2
    for _ in range(20):
        slack = (hi - lo) - scale * np.ptp(q, axis=0)
        pos = q * scale + (lo + hi) / 2 + rng.uniform(-0.5, 0.5, 3) * slack
        R_wb = (Rz * R_b).as_matrix()
        traj = Trajectory(t, pos + R_wb @ T_BS_EUROC[:3, 3], t, R_wb @ T_BS_EUROC[:3, :3])
        dense = traj.poses(np.arange(0.0, traj.duration, 0.02))[:, :3, 3]
        if path_is_clear(scene, dense, margin):
            return traj
        scale *= 0.9
    raise ValueError("scene: could not fit the MAV path into the free space")
