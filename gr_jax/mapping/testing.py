"""An analytic box-room scene (ray-cast in closed form) for TSDF tests and benchmarks.

The room is an axis-aligned box seen from inside; the objects are axis-aligned boxes seen from
outside. Depth is exact z-depth; colour is a smooth function of the hit point.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclasses.dataclass(frozen=True)
class BoxRoom:
    """room: (min, max) of the enclosing box; objects: boxes inside it."""

    room: Box = ((0.0, 0.0, 0.0), (4.0, 3.0, 2.5))
    objects: tuple[Box, ...] = (((1.2, 0.9, 0.0), (2.0, 1.7, 0.8)),
                                ((2.6, 1.8, 0.0), (3.2, 2.4, 1.4)))

    def mesh(self) -> trimesh.Trimesh:
        """Ground-truth surface: the room's walls plus every object box."""
        boxes = [trimesh.creation.box(bounds=np.asarray(b, np.float64))
                 for b in (self.room,) + self.objects]
        return trimesh.util.concatenate(boxes)


def _slabs(o, d, box):
    lo, hi = (np.asarray(b, np.float64) for b in box)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (lo - o) * inv, (hi - o) * inv
    t1 = np.nan_to_num(t1, nan=-np.inf)
    t2 = np.nan_to_num(t2, nan=np.inf)
    return np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)


def render(scene: BoxRoom, K, T_wc, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(depth [H, W] float32 z-depth, rgb [H, W, 3] float32) from camera T_wc inside the room."""
    K, T_wc = np.asarray(K, np.float64), np.asarray(T_wc, np.float64)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    ray_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = ray_c @ T_wc[:3, :3].T
    o = T_wc[:3, 3]
    _, t = _slabs(o, d, scene.room)
    for box in scene.objects:
        t_in, t_out = _slabs(o, d, box)
        hit = (t_in <= t_out) & (t_in > 0)
        t = np.where(hit, np.minimum(t, t_in), t)
    rgb = colour_at(o + d * t[..., None])
    return t.astype(np.float32), rgb.astype(np.float32)


def colour_at(p: np.ndarray) -> np.ndarray:
    """Scene colour [..., 3] in [0, 1] at world points p [..., 3]."""
    return 0.5 + 0.4 * np.sin(np.stack([3.0 * p[..., 0] + 1.0, 2.0 * p[..., 1] + 2.0,
                                        4.0 * p[..., 2] + 0.5], -1))


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_wc [4, 4] of an OpenCV camera at eye looking at target (y down, toward -up)."""
    eye, target, up = (np.asarray(a, np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], -1)
    T[:3, 3] = eye
    return T


def orbit(scene: BoxRoom, num_frames: int, radius: float = 1.0, height: float = 1.4,
          turns: float = 1.0) -> np.ndarray:
    """[N, 4, 4] T_wc circling the room centre, looking outward at the walls and objects."""
    lo, hi = (np.asarray(b, np.float64) for b in scene.room)
    c = 0.5 * (lo + hi)
    poses = []
    for a in np.linspace(0.0, 2 * np.pi * turns, num_frames, endpoint=False):
        eye = np.array([c[0] + 0.3 * np.cos(a), c[1] + 0.3 * np.sin(a), height])
        target = np.array([c[0] + radius * 2 * np.cos(a + 0.4), c[1] + radius * 2 * np.sin(a + 0.4),
                           0.6 + 0.3 * np.sin(3 * a)])
        poses.append(look_at(eye, target))
    return np.stack(poses)


def intrinsics(width: int, height: int, fov_x_deg: float = 70.0) -> np.ndarray:
    """[3, 3] pinhole K with square pixels and the principal point at the image centre."""
    f = 0.5 * width / np.tan(np.deg2rad(fov_x_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], np.float64)


def mav_poses(num_frames: int, fps: float = 30.0, start: float = 5.0,
              scale: float = 0.6) -> np.ndarray:
    """[N, 4, 4] T_wc of the EuRoC MH_04 camera (real MAV motion), positions scaled by `scale`.

    The packaged 20 Hz ground truth is interpolated (positions linearly, rotations by slerp);
    past the recording's end the time runs back (ping-pong), so any length is real motion.
    """
    from scipy.spatial.transform import Rotation, Slerp

    from gr_jax.data.synthetic.motions import T_BS_EUROC, load_mh04

    rows = load_mh04()
    span = rows[-1, 0] - start
    t = start + np.arange(num_frames) / fps - start
    t = start + np.abs((t + span) % (2 * span) - span)
    pos = np.stack([np.interp(t, rows[:, 0], rows[:, 1 + k]) for k in range(3)], -1) * scale
    R = Slerp(rows[:, 0], Rotation.from_quat(rows[:, 4:8]))(t).as_matrix()
    T_wb = np.tile(np.eye(4), (num_frames, 1, 1))
    T_wb[:, :3, :3], T_wb[:, :3, 3] = R, pos
    return T_wb @ T_BS_EUROC


def large_room(poses: np.ndarray, margin: float = 1.5, pitch: float = 3.0,
               clearance: float = 0.8) -> BoxRoom:
    """A hall around camera centres poses [N, 4, 4]: floor at z = 0, pillars on a grid of
    `pitch` metres wherever no camera comes within `clearance` of them."""
    c = poses[:, :3, 3]
    lo = np.minimum(c.min(0) - margin, [np.inf, np.inf, 0.0])
    lo[2] = min(0.0, c[:, 2].min() - margin)
    hi = c.max(0) + margin
    hi[2] = max(hi[2], lo[2] + 3.0)
    pillars = []
    for x in np.arange(lo[0] + pitch / 2, hi[0] - 0.5, pitch):
        for y in np.arange(lo[1] + pitch / 2, hi[1] - 0.5, pitch):
            box_lo, box_hi = np.array([x - 0.3, y - 0.3, lo[2]]), np.array([x + 0.3, y + 0.3,
                                                                            hi[2]])
            gap = np.maximum(np.maximum(box_lo - c, c - box_hi), 0.0)
            if np.linalg.norm(gap[:, :2], axis=1).min() > clearance:
                pillars.append((tuple(box_lo), tuple(box_hi)))
    return BoxRoom(room=(tuple(lo), tuple(hi)), objects=tuple(pillars))


def renderer(scene: BoxRoom, K, width: int, height: int):
    """Jitted `render` for one scene and camera: T_wc [4, 4] -> (depth [H, W], rgb [H, W, 3]).

    float32 on device, for long benchmark sequences (the numpy `render` is the reference).
    """
    import jax
    import jax.numpy as jnp

    K = np.asarray(K, np.float64)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    ray_c = jnp.asarray(np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1],
                                  np.ones_like(u)], -1), jnp.float32)
    boxes = np.asarray((scene.room,) + scene.objects, np.float32)  # [M, 2, 3]

    def slabs(o, inv, box):
        t1, t2 = (box[0] - o) * inv, (box[1] - o) * inv
        return jnp.minimum(t1, t2).max(-1), jnp.maximum(t1, t2).min(-1)

    @jax.jit
    def render_one(T_wc):
        d = ray_c @ T_wc[:3, :3].T
        o = T_wc[:3, 3]
        inv = 1.0 / jnp.where(d == 0, 1e-12, d)
        _, t = slabs(o, inv, boxes[0])
        for box in boxes[1:]:
            t_in, t_out = slabs(o, inv, box)
            t = jnp.where((t_in <= t_out) & (t_in > 0), jnp.minimum(t, t_in), t)
        p = o + d * t[..., None]
        rgb = 0.5 + 0.4 * jnp.sin(jnp.stack([3.0 * p[..., 0] + 1.0, 2.0 * p[..., 1] + 2.0,
                                             4.0 * p[..., 2] + 0.5], -1))
        return t, rgb

    return lambda T_wc: render_one(jnp.asarray(T_wc, jnp.float32))
