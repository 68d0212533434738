"""Domain-randomised training views: hundreds of rooms, independent random cameras, rendered
once at the network resolution and cached. Train side only: textures come from the `train`
photographs, room seeds (20000+) are disjoint from the splits' (train 1000+, val 5000+,
test 9000+), and val/test are served unchanged by `gr_jax.data.synthetic.load_sequence`.

What varies per room: size class (office 3-5 m ... hall 12-18 m, ceilings 2.3-6 m), style
(furnished / lowtex / open), furniture count (`make_scene(clutter=...)`), texture scale (per
surface, log-normal), light power and ambient level, light colour (a white-balance cast),
sensor gain / noise / vignetting. Per view: camera mode (hand-held, MAV flight incl. high and
pitched views, desk views looking down at close range, low robot views), position in the free
space, yaw toward open space, pitch and roll, optional motion blur (averaged sub-renders along
a random small velocity) and defocus blur.

Cache: `cache_dir()/synthetic/randomized/<name>_<W>x<H>_<N>/{rgb.npy, depth.npy, meta.json}`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.data.sequence import InMemorySequence, cache_dir
from gr_jax.data.synthetic.dataset import load_sequence as load_split_sequence
from gr_jax.data.synthetic.dataset import synthetic_intrinsics
from gr_jax.data.synthetic.motions import free_distance
from gr_jax.data.synthetic.primitives import Scene, scene_clearance
from gr_jax.data.synthetic.renderer import render
from gr_jax.data.synthetic.scenes import STYLES, make_scene
from gr_jax.data.synthetic.sensor import apply_sensor
from gr_jax.data.synthetic.splits import list_sequences as list_split_sequences
from gr_jax.data.synthetic.trajectories import look_at

RANDOMIZED_VERSION = 1  # bump whenever the sampling below changes its output
SEED0 = 20000
# Room size classes: (probability, (Lx lo, hi), (Ly lo, hi), (Lz lo, hi), clutter lo, hi)
ROOM_CLASSES = {
    "office": (0.25, (3.0, 5.0), (2.8, 4.5), (2.3, 2.8), 0.6, 1.4),
    "room": (0.35, (4.5, 7.0), (4.0, 6.0), (2.5, 3.1), 0.8, 1.6),
    "large": (0.25, (7.0, 11.0), (6.0, 9.0), (3.0, 4.2), 1.2, 2.2),
    "hall": (0.15, (11.0, 18.0), (9.0, 14.0), (4.0, 6.0), 1.5, 3.0),
}
# Camera modes: (probability, height range (m above floor, hi clipped below the ceiling),
# pitch mean / std (rad, + up), roll std, least free distance along the view)
CAMERA_MODES = {
    "handheld": (0.35, (1.1, 1.8), (-0.1, 0.2), 0.05, 0.8),
    "mav": (0.3, (0.5, 5.5), (-0.25, 0.3), 0.15, 0.8),
    "desk": (0.2, (0.35, 1.1), (-0.75, 0.25), 0.08, 0.3),
    "low": (0.15, (0.15, 0.5), (0.0, 0.12), 0.03, 0.6),
}
MAX_VIEW_TRIES = 40


@dataclasses.dataclass(frozen=True)
class RoomParams:
    """The randomised settings of one room (besides the scene's own seeded layout)."""

    seed: int
    size_class: str
    room_size: tuple[float, float, float]
    style: str
    clutter: float
    uv_scale: float  # global texture-scale factor (per-surface jitter on top)
    light_gain: float
    ambient_gain: float
    tint: tuple[float, float, float]  # white-balance cast of the light
    gain: float  # sensor exposure gain
    read_noise: float
    shot_noise: float
    vignetting: float


def room_names(count: int, first: int = 0) -> list[str]:
    """The names of rooms first .. first + count - 1."""
    return [f"dr_{i:04d}" for i in range(first, first + count)]


def _index(name: str) -> int:
    if not name.startswith("dr_") or not name[3:].isdigit():
        raise ValueError(f"randomized room name: expected 'dr_NNNN', got {name!r}")
    return int(name[3:])


def room_params(index: int) -> RoomParams:
    """Deterministic settings of room `index` (seed SEED0 + index)."""
    seed = SEED0 + index
    rng = np.random.default_rng([seed, 1])
    classes = list(ROOM_CLASSES)
    c = classes[int(rng.choice(len(classes), p=[ROOM_CLASSES[k][0] for k in classes]))]
    _, lx, ly, lz, c_lo, c_hi = ROOM_CLASSES[c]
    size = (float(rng.uniform(*lx)), float(rng.uniform(*ly)), float(rng.uniform(*lz)))
    tint = rng.uniform(0.8, 1.2, 3)
    return RoomParams(
        seed=seed, size_class=c, room_size=size,
        style=STYLES[int(rng.choice(3, p=[0.5, 0.2, 0.3]))],
        clutter=float(rng.uniform(c_lo, c_hi)), uv_scale=float(np.exp(rng.normal(0, 0.35))),
        light_gain=float(np.exp(rng.normal(0, 0.35))),
        ambient_gain=float(rng.uniform(0.6, 1.4)), tint=tuple(float(t) for t in tint / tint.mean()),
        gain=float(np.exp(rng.normal(0, 0.25))), read_noise=float(rng.uniform(0.002, 0.012)),
        shot_noise=float(rng.uniform(0.0003, 0.003)), vignetting=float(rng.uniform(0.0, 0.4)))


def room_scene(p: RoomParams) -> Scene:
    """The room's scene: `make_scene` with the size / style / clutter, then texture scale and
    lighting jitter applied to the scene arrays."""
    scene = make_scene(p.seed, texture_group="train", style=p.style, room_size=p.room_size,
                       clutter=p.clutter)
    rng = np.random.default_rng([p.seed, 2])
    jitter = np.exp(rng.normal(0, 0.25, scene.uv_scale.shape)) * p.uv_scale
    return dataclasses.replace(
        scene, uv_scale=scene.uv_scale * jnp.asarray(jitter, jnp.float32),
        light_power=scene.light_power * p.light_gain, ambient=scene.ambient * p.ambient_gain)


def sample_view(rng: np.random.Generator, scene: Scene) -> tuple[np.ndarray, str]:
    """A random camera pose T_wc [4, 4] in the room's free space, and its mode name."""
    modes = list(CAMERA_MODES)
    mode = modes[int(rng.choice(len(modes), p=[CAMERA_MODES[m][0] for m in modes]))]
    _, (z_lo, z_hi), (pitch_mu, pitch_sd), roll_sd, min_free = CAMERA_MODES[mode]
    room = np.asarray(scene.room, np.float64)
    z_hi = min(z_hi, room[2] - 0.3)
    margin = 0.15 if mode in ("desk", "low") else 0.3
    for _ in range(MAX_VIEW_TRIES):
        p = rng.uniform([margin, margin, min(z_lo, z_hi)], [room[0] - margin, room[1] - margin,
                                                            z_hi])
        if scene_clearance(scene, p[None])[0] < margin:
            continue
        yaw = rng.uniform(0, 2 * np.pi, 8)
        pitch = np.clip(rng.normal(pitch_mu, pitch_sd, 8), -1.3, 0.6)
        d = np.stack([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.sin(pitch)], 1)
        ok = np.nonzero(free_distance(scene, p, d, far=2.0) >= min_free)[0]
        if len(ok):
            k = int(rng.choice(ok))
            T = np.eye(4)
            T[:3, :3] = look_at(p, p + d[k], rng.normal(0, roll_sd))
            T[:3, 3] = p
            return T, mode
    raise ValueError("randomized room: no free camera position found")


def _small_motion(rng: np.random.Generator, T: np.ndarray, samples: int) -> np.ndarray:
    """[samples, 4, 4] poses around T along a random velocity (motion blur over the exposure)."""
    v = rng.normal(0, 1, 3) * rng.uniform(0.0, 0.02)  # metres over the exposure
    w = rng.normal(0, 1, 3) * rng.uniform(0.0, 0.04)  # radians over the exposure
    out = []
    for s in (np.arange(samples) + 0.5) / samples - 0.5:
        a = w * s
        th = np.linalg.norm(a)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        R = np.eye(3) + (np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K if th else 0)
        Ts = T.copy()
        Ts[:3, :3] = T[:3, :3] @ R
        Ts[:3, 3] = T[:3, 3] + T[:3, :3] @ (v * s)
        out.append(Ts)
    return np.asarray(out)


def _defocus(img: jax.Array, sigma: float) -> jax.Array:
    """Separable Gaussian blur of an [H, W, 3] image (edge padding)."""
    r = max(1, int(np.ceil(2 * sigma)))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k = jnp.asarray(k / k.sum(), jnp.float32)
    p = jnp.pad(img, ((r, r), (r, r), (0, 0)), mode="edge")
    H, W = img.shape[:2]
    p = sum(k[i] * p[i:i + H] for i in range(2 * r + 1))
    return sum(k[i] * p[:, i:i + W] for i in range(2 * r + 1))


def render_room(index: int, width: int, height: int, views: int) -> tuple[np.ndarray, np.ndarray]:
    """Room `index`: (rgb uint8 [views, H, W, 3], depth float32 [views, H, W])."""
    p = room_params(index)
    scene = room_scene(p)
    intr = synthetic_intrinsics(width, height)
    rng = np.random.default_rng([p.seed, 3])
    plans = []
    for _ in range(views):
        T, _ = sample_view(rng, scene)
        blur = rng.uniform() < 0.25
        poses = _small_motion(rng, T, 3) if blur else T[None]
        sigma = float(rng.uniform(0.5, 1.2)) if rng.uniform() < 0.15 else 0.0
        plans.append((poses, sigma, int(rng.integers(2**31))))
    tint = jnp.asarray(p.tint, jnp.float32)

    def one(plan):
        poses, sigma, key = plan
        outs = [render(scene, intr, jnp.asarray(T, jnp.float32), normals=False) for T in poses]
        irr = sum(o["rgb"] for o in outs) / len(outs) * tint
        if sigma:
            irr = _defocus(irr, sigma)
        img = apply_sensor(irr, jax.random.PRNGKey(key), p.vignetting, p.gain, p.read_noise,
                           p.shot_noise)
        return np.asarray(img), np.asarray(outs[len(outs) // 2]["depth"])

    with ThreadPoolExecutor(2) as pool:  # two frames in flight, one per core
        frames = list(pool.map(one, plans))
    return np.stack([f[0] for f in frames]), np.stack([f[1] for f in frames])


def room_folder(name: str, width: int, height: int, views: int) -> Path:
    return cache_dir() / "synthetic" / "randomized" / f"{name}_{width}x{height}_{views}"


def load_room(name: str, width: int, height: int, views: int,
              cache: bool = True) -> InMemorySequence:
    """The views of one randomised room as a sequence (rgb float32 [0, 1], depth), cached."""
    folder = room_folder(name, width, height, views)
    info = {"version": RANDOMIZED_VERSION, "params": dataclasses.asdict(room_params(_index(name)))}
    info = json.loads(json.dumps(info))  # as read back (tuples become lists)
    try:
        if cache and json.loads((folder / "meta.json").read_text()) == info:
            rgb, depth = np.load(folder / "rgb.npy"), np.load(folder / "depth.npy")
        else:
            raise FileNotFoundError
    except (OSError, ValueError):
        rgb, depth = render_room(_index(name), width, height, views)
        if cache:
            tmp = folder.with_name(f"{folder.name}.tmp-{os.getpid()}")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir(parents=True)
            np.save(tmp / "rgb.npy", rgb)
            np.save(tmp / "depth.npy", depth)
            (tmp / "meta.json").write_text(json.dumps(info, indent=1))
            shutil.rmtree(folder, ignore_errors=True)
            os.replace(tmp, folder)
    return InMemorySequence(f"synthetic/randomized/{name}", synthetic_intrinsics(width, height),
                            np.arange(views) / 30.0, rgb.astype(np.float32) / 255.0, depth)


class RandomizedSource:
    """A pretraining data source: `train` = `rooms` randomised rooms of `views` views each,
    from room index `first` on; `val` / `test` = the synthetic splits unchanged."""

    def __init__(self, rooms: int, views: int, first: int = 0):
        if rooms < 1 or views < 1:
            raise ValueError(f"rooms/views: need >= 1, got {rooms}/{views}")
        if first < 0:
            raise ValueError(f"first room: need >= 0, got {first}")
        self.rooms, self.views, self.first = rooms, views, first

    def list_sequences(self, split: str) -> list[str]:
        return (room_names(self.rooms, self.first) if split == "train"
                else list_split_sequences(split))

    def load_sequence(self, split: str, name: str, *, width: int = 320, height: int = 240,
                      num_frames: int | None = None, **kw):
        if split == "train":
            return load_room(name, width, height, self.views if num_frames is None
                             else int(num_frames))
        return load_split_sequence(split, name, width=width, height=height,
                                   num_frames=num_frames, **kw)


class MixedSource(RandomizedSource):
    """`train` = `rooms` randomised rooms of `views` views each plus every room of the
    synthetic train split (`split_frames` frames each, its own trajectories); `val` / `test` =
    the synthetic splits unchanged."""

    def __init__(self, rooms: int, views: int, split_frames: int = 80, first: int = 0):
        super().__init__(rooms, views, first)
        if split_frames < 1:
            raise ValueError(f"split_frames: need >= 1, got {split_frames}")
        self.split_frames = split_frames

    def list_sequences(self, split: str) -> list[str]:
        names = super().list_sequences(split)
        return names + list_split_sequences("train") if split == "train" else names

    def load_sequence(self, split: str, name: str, *, width: int = 320, height: int = 240,
                      num_frames: int | None = None, **kw):
        if split == "train" and name not in room_names(self.rooms, self.first):
            return load_split_sequence("train", name, width=width, height=height,
                                       num_frames=self.split_frames, **kw)
        return super().load_sequence(split, name, width=width, height=height,
                                     num_frames=num_frames, **kw)
