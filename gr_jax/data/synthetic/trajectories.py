"""Camera trajectories as smooth (C2) functions of time, with exact static / pure-rotation holds.

A trajectory is a position spline and an orientation spline (scipy `RotationSpline`) of the
camera, each evaluated at its own warped time: a hold interval [a, b] slows the warped time
smoothly to a stop (quintic smoothstep ramps, so velocity and acceleration stay continuous) and
releases it again. Holding the position warp alone gives pure rotation; holding both gives a
static camera. An optional hand shake (sums of sinusoids in warped time) adds the
high-frequency jitter of a hand-held camera and stops during holds too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation, RotationSpline


def smoothstep_integral(x: np.ndarray) -> np.ndarray:
    """Integral from 0 to x of the quintic smoothstep 6x^5 - 15x^4 + 10x^3, x clipped to [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return x**6 - 3 * x**5 + 2.5 * x**4


def warp_time(t: np.ndarray, holds: tuple[tuple[float, float], ...], ramp: float) -> np.ndarray:
    """Warped time s(t) = t - (time spent held): ds/dt falls 1 -> 0 -> 1 over each hold."""
    t = np.asarray(t, np.float64)
    s = t.copy()
    for a, b in holds:
        r = min(ramp, (b - a) / 2)
        flat = np.clip(t - (a + r), 0.0, b - a - 2 * r)
        x_out = (t - (b - r)) / r
        s -= (r * smoothstep_integral((t - a) / r) + flat
              + r * (np.clip(x_out, 0, 1) - smoothstep_integral(x_out)))
    return s


def held_time(holds: tuple[tuple[float, float], ...], ramp: float) -> float:
    """Total time removed from the warped clock by `holds` (after each hold has ended)."""
    return float(sum(b - a - min(ramp, (b - a) / 2) for a, b in holds))


def look_at(position: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """Camera-to-world rotation (OpenCV x right, y down, z forward) facing target; world z up."""
    z = np.asarray(target, np.float64) - position
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    return R @ Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix()


@dataclasses.dataclass(frozen=True)
class Shake:
    """Hand shake: per axis sums of sinusoids, translation (m) and rotation vector (rad)."""

    freq: np.ndarray  # [K] Hz
    phase: np.ndarray  # [6, K]
    amp: np.ndarray  # [6, K]: rows 0-2 translation, 3-5 rotation

    @classmethod
    def random(cls, rng: np.random.Generator, trans: float = 0.002, rot: float = 0.004,
               k: int = 3) -> Shake:
        freq = rng.uniform(0.7, 4.0, k)
        amp = rng.uniform(0.5, 1.0, (6, k)) * np.array([trans] * 3 + [rot] * 3)[:, None]
        return cls(freq, rng.uniform(0, 2 * np.pi, (6, k)), amp)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """[N, 6] offsets at warped times s [N]."""
        arg = 2 * np.pi * self.freq[None, None] * s[:, None, None] + self.phase[None]
        return np.sum(self.amp[None] * np.sin(arg), axis=-1)


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """T_wc(t) of a camera: splines over warped time, holds, optional shake.

    Keyframes: positions [Kp, 3] at warped times `pos_knots`, rotations R_wc [Kr, 3, 3] at
    `rot_knots`; each warp has its own holds (`pos_holds`, `rot_holds`, in real time).
    """

    pos_knots: np.ndarray
    positions: np.ndarray
    rot_knots: np.ndarray
    rotations: np.ndarray
    pos_holds: tuple[tuple[float, float], ...] = ()
    rot_holds: tuple[tuple[float, float], ...] = ()
    ramp: float = 0.4
    shake: Shake | None = None

    def __post_init__(self):
        k = min(5, len(self.pos_knots) - 1)
        object.__setattr__(self, "_pos", make_interp_spline(self.pos_knots, self.positions, k=k))
        object.__setattr__(self, "_rot", RotationSpline(self.rot_knots,
                                                         Rotation.from_matrix(self.rotations)))

    @property
    def duration(self) -> float:
        """Real time span covered by the keyframes and the holds."""
        return min(float(self.pos_knots[-1]) + held_time(self.pos_holds, self.ramp),
                   float(self.rot_knots[-1]) + held_time(self.rot_holds, self.ramp))

    def poses(self, t) -> np.ndarray:
        """[N, 4, 4] float64 T_wc at times t [N] (seconds from the trajectory start)."""
        t = np.atleast_1d(np.asarray(t, np.float64))
        s_p = np.clip(warp_time(t, self.pos_holds, self.ramp), *self.pos_knots[[0, -1]])
        s_r = np.clip(warp_time(t, self.rot_holds, self.ramp), *self.rot_knots[[0, -1]])
        p = self._pos(s_p)
        R = self._rot(s_r).as_matrix()
        if self.shake is not None:
            p = p + self.shake(s_p)[:, :3]
            R = R @ Rotation.from_rotvec(self.shake(s_r)[:, 3:]).as_matrix()
        T = np.zeros((len(t), 4, 4))
        T[:, :3, :3] = R
        T[:, :3, 3] = p
        T[:, 3, 3] = 1.0
        return T
