"""Procedural rooms from a seed: textured walls, floor, ceiling, furniture, thin slabs, lights.

World frame: z up (gravity along -z), the room spans [0, Lx] x [0, Ly] x [0, Lz]. Furniture
stands against the walls (cabinets, shelves, posters, a door) and on the floor (table, bins,
balls, a rug, a sheet of paper); the middle of the room stays open for the camera.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from gr_jax.data.synthetic import textures as tx
from gr_jax.data.synthetic.primitives import (
    BOX,
    CYLINDER,
    KIND_COUNT,
    N_LIGHTS,
    N_PLANES,
    SPHERE,
    Scene,
    room_planes,
)
from gr_jax.data.synthetic.shading import pack_rgb

STYLES = ("furnished", "lowtex", "open")


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# Walls as (inward normal yaw, coordinate along the wall axis): x=0, x=Lx, y=0, y=Ly.
_WALL_YAW = (0.0, np.pi, np.pi / 2, -np.pi / 2)


@dataclasses.dataclass
class _Layout:
    rng: np.random.Generator
    group: str
    style: str
    room: np.ndarray
    items: dict = dataclasses.field(default_factory=lambda: {BOX: [], CYLINDER: [], SPHERE: []})
    footprints: list = dataclasses.field(default_factory=list)

    def texture(self, surface: str) -> np.ndarray:
        """A texture for a surface role, drawn by the style's low/high-texture mix."""
        rng = self.rng
        p_plain = {"furnished": 0.25, "lowtex": 0.9, "open": 0.25}[self.style]
        if surface == "poster":
            return tx.photo_texture(rng, self.group)
        if surface == "ceiling" or rng.uniform() < p_plain:
            amp = 0.01 if self.style == "lowtex" else rng.uniform(0.01, 0.05)
            return tx.plain_texture(rng, amplitude=amp)
        if rng.uniform() < 0.55:
            return tx.photo_texture(rng, self.group)
        return tx.noise_texture(rng)

    def inside(self, cx: float, cy: float, hx: float, hy: float) -> bool:
        """Footprint AABB inside the room."""
        lx, ly = self.room[:2]
        return cx - hx >= 0 and cy - hy >= 0 and cx + hx <= lx and cy + hy <= ly

    def free(self, cx: float, cy: float, hx: float, hy: float, margin: float = 0.05) -> bool:
        """Footprint AABB inside the room and not overlapping a previous footprint."""
        if not self.inside(cx, cy, hx, hy):
            return False
        return all(abs(cx - fx) > hx + fhx + margin or abs(cy - fy) > hy + fhy + margin
                   for fx, fy, fhx, fhy in self.footprints)

    def add(self, kind: int, center, rot, size, surface: str, uv_scale: float,
            footprint: bool = True) -> bool:
        if len(self.items[kind]) >= KIND_COUNT[kind]:
            return False
        center = np.asarray(center, np.float64)
        size = np.asarray(size, np.float64)
        ext = np.abs(rot[:2, :]) @ size if kind == BOX else size[:2]
        if not (self.free if footprint else self.inside)(center[0], center[1], ext[0], ext[1]):
            return False
        if footprint:
            self.footprints.append((center[0], center[1], ext[0], ext[1]))
        self.items[kind].append((center, rot, size, self.texture(surface), uv_scale))
        return True

    def wall_point(self, wall: int, along: float, offset: float) -> np.ndarray:
        """Floor point `offset` metres into the room from wall `wall`, `along` in [0, 1]."""
        lx, ly = self.room[:2]
        return [np.array([offset, along * ly]), np.array([lx - offset, along * ly]),
                np.array([along * lx, offset]), np.array([along * lx, ly - offset])][wall]


def _wall_furniture(lay: _Layout, count: int) -> None:
    rng = lay.rng
    for _ in range(count * 6):
        if count <= 0:
            break
        wall = int(rng.integers(4))
        w, d, h = rng.uniform(0.5, 1.6), rng.uniform(0.3, 0.7), rng.uniform(0.4, 2.0)
        xy = lay.wall_point(wall, rng.uniform(0.1, 0.9), d / 2 + 0.02)
        rot = _yaw(_WALL_YAW[wall] + rng.normal(0, 0.05))
        if lay.add(BOX, [*xy, h / 2], rot, [d / 2, w / 2, h / 2], "furniture",
                   rng.uniform(0.3, 1.0)):
            count -= 1
            if rng.uniform() < 0.5:
                s = rng.uniform(0.08, 0.2, size=3)
                top = [*(xy + rng.uniform(-0.1, 0.1, 2)), h + s[2]]
                lay.add(BOX, top, _yaw(rng.uniform(0, np.pi)), s, "furniture",
                        rng.uniform(0.2, 0.5), footprint=False)


def _table(lay: _Layout) -> None:
    rng = lay.rng
    lx, ly = lay.room[:2]
    hx, hy, h = rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.45), rng.uniform(0.7, 0.8)
    for _ in range(20):
        wall = int(rng.integers(4))
        xy = lay.wall_point(wall, rng.uniform(0.2, 0.8), max(hx, hy) + rng.uniform(0.3, 0.6))
        rot = _yaw(_WALL_YAW[wall] + rng.normal(0, 0.2))
        ext = np.abs(rot[:2, :2]) @ np.array([hx, hy])
        if not lay.free(xy[0], xy[1], ext[0], ext[1]):
            continue
        lay.footprints.append((xy[0], xy[1], ext[0], ext[1]))
        lay.add(BOX, [*xy, h - 0.02], rot, [hx, hy, 0.02], "furniture", rng.uniform(0.3, 0.8),
                footprint=False)
        for side in (-1, 1):
            leg = xy + rot[:2, 0] * side * (hx - 0.05)
            lay.add(BOX, [*leg, (h - 0.04) / 2], rot, [0.02, hy - 0.03, (h - 0.04) / 2],
                    "furniture", 0.5, footprint=False)
        if rng.uniform() < 0.7:
            r = rng.uniform(0.06, 0.12)
            off = rot[:2, :2] @ (rng.uniform(-0.5, 0.5, 2) * [hx, hy])
            lay.add(SPHERE, [*(xy + off), h + r], np.eye(3), [r, r, r], "furniture", np.pi * r,
                    footprint=False)
        return


def _wall_slabs(lay: _Layout, posters: int, door: bool) -> None:
    """Posters and a door: thin boxes flush on walls, local z into the wall, y down."""
    rng = lay.rng
    lz = lay.room[2]
    items = [("door", 0.45, 1.0)] * int(door) + [("poster", 0.0, 0.0)] * posters
    for role, hw, hh in items:
        for _ in range(10):
            if role == "poster":
                hw, hh = rng.uniform(0.2, 0.6), rng.uniform(0.15, 0.45)
                zc = rng.uniform(1.0, min(lz - 0.3, 2.0))
            else:
                zc = hh
            wall = int(rng.integers(4))
            xy = lay.wall_point(wall, rng.uniform(0.15, 0.85), 0.006)
            n = _yaw(_WALL_YAW[wall])[:, 0]
            down = np.array([0.0, 0.0, -1.0])
            rot = np.stack([np.cross(-down, n), down, -n], axis=1)
            if lay.add(BOX, [*xy, zc], rot, [hw, hh, 0.005], role, 2 * max(hw, hh),
                       footprint=role == "door"):
                break


def _floor_items(lay: _Layout, bins: int, balls: int, lamp: bool) -> None:
    rng = lay.rng
    lx, ly = lay.room[:2]
    for _ in range(bins * 8):
        if bins <= 0:
            break
        r, hz = rng.uniform(0.1, 0.25), rng.uniform(0.15, 0.45)
        xy = lay.wall_point(int(rng.integers(4)), rng.uniform(0.05, 0.95),
                            r + rng.uniform(0.05, 0.6))
        k = max(1, round(np.pi * r / 0.4))
        bins -= lay.add(CYLINDER, [*xy, hz], np.eye(3), [r, r, hz], "furniture", np.pi * r / k)
    for _ in range(balls * 8):
        if balls <= 0:
            break
        r = rng.uniform(0.08, 0.22)
        xy = lay.wall_point(int(rng.integers(4)), rng.uniform(0.05, 0.95),
                            r + rng.uniform(0.05, 0.8))
        balls -= lay.add(SPHERE, [*xy, r], np.eye(3), [r, r, r], "furniture", np.pi * r / 2)
    if lamp:
        for _ in range(10):
            h = rng.uniform(1.3, 1.8)
            xy = lay.wall_point(int(rng.integers(4)), rng.uniform(0.05, 0.95), 0.25)
            if lay.add(CYLINDER, [*xy, h / 2], np.eye(3), [0.025, 0.025, h / 2], "furniture",
                       np.pi * 0.025):
                lay.add(SPHERE, [*xy, h + 0.14], np.eye(3), [0.15, 0.15, 0.15], "ceiling",
                        np.pi * 0.15 / 2, footprint=False)
                break
    rug = [rng.uniform(0.5, 1.0), rng.uniform(0.4, 0.8), 0.003]
    for _ in range(10):
        xy = rng.uniform([rug[0], rug[1]], [lx - rug[0], ly - rug[1]])
        if lay.add(BOX, [*xy, 0.003], _yaw(rng.uniform(0, np.pi)), rug, "rug",
                   rng.uniform(0.3, 1.0), footprint=False):
            break
    paper = [0.105, 0.1485, 0.001]
    xy = rng.uniform([1.0, 1.0], [lx - 1.0, ly - 1.0])
    lay.add(BOX, [*xy, 0.007], _yaw(rng.uniform(0, np.pi)), paper, "poster", 0.297,
            footprint=False)


def _lights(rng: np.random.Generator, room: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = int(rng.integers(1, N_LIGHTS + 1))
    pos = np.zeros((N_LIGHTS, 3))
    power = np.zeros(N_LIGHTS)
    pos[:n] = rng.uniform([0.2, 0.2, 0.0], [0.8, 0.8, 0.0], size=(n, 3)) * room
    pos[:n, 2] = room[2] - 0.3
    power[:n] = rng.uniform(0.8, 1.3, n) * (1.0 + room[2] ** 2) * 0.8 / n
    return pos, power


def make_scene(seed: int, *, texture_group: str = "train", style: str = "furnished",
               room_size: tuple[float, float, float] | None = None,
               clutter: float = 1.0) -> Scene:
    """A random room from `seed`; `style` in STYLES, textures from `texture_group`'s photographs.

    clutter scales the drawn furniture / poster / bin / ball counts (1: the splits' rooms; the
    draws themselves do not change, so clutter=1 gives the same room as before)."""
    if texture_group not in tx.PHOTO_GROUPS:
        raise ValueError(f"texture_group: expected one of {sorted(tx.PHOTO_GROUPS)}, "
                         f"got {texture_group!r}")
    if style not in STYLES:
        raise ValueError(f"style: expected one of {STYLES}, got {style!r}")
    rng = np.random.default_rng(seed)
    room = np.asarray(room_size if room_size is not None else
                      [rng.uniform(4.5, 7.0), rng.uniform(4.0, 6.0), rng.uniform(2.5, 3.1)])
    lay = _Layout(rng, texture_group, style, room)
    lowtex = style == "lowtex"
    n = lambda k: round(int(k) * clutter)  # noqa: E731
    _wall_furniture(lay, n(rng.integers(3, 6)))
    if style == "furnished":
        _table(lay)
    _wall_slabs(lay, posters=1 if lowtex else n(rng.integers(2, 5)), door=rng.uniform() < 0.7)
    _floor_items(lay, bins=n(rng.integers(1, 4)), balls=n(rng.integers(0, 3)),
                 lamp=rng.uniform() < 0.5)

    p_center, p_rot, p_size = room_planes(room)
    plane_tex = [lay.texture("floor"), lay.texture("ceiling")] + [lay.texture("wall")
                                                                  for _ in range(4)]
    plane_scale = [rng.uniform(0.4, 1.2), 2.0] + list(rng.uniform(0.6, 1.6, 4))
    rows = [(p_center[i], p_rot[i], p_size[i], plane_tex[i], plane_scale[i], True)
            for i in range(N_PLANES)]
    blank = tx.plain_texture(rng)
    for kind in (BOX, CYLINDER, SPHERE):
        items = lay.items[kind]
        rows += [(*it, True) for it in items]
        rows += [(np.zeros(3), np.eye(3), np.full(3, 1e-3), blank, 1.0, False)
                 ] * (KIND_COUNT[kind] - len(items))
    center, rot, size, texs, uv_scale, active = zip(*rows, strict=True)
    texels, offsets = tx.pack_textures(list(texs))
    light_pos, light_power = _lights(rng, room)
    f32 = lambda a: jnp.asarray(np.asarray(a), jnp.float32)
    return Scene(center=f32(center), rot=f32(rot), size=f32(size),
                 active=jnp.asarray(np.asarray(active)), uv_scale=f32(uv_scale),
                 texels=pack_rgb(jnp.asarray(texels.T)),
                 tex_offset=jnp.asarray(offsets),
                 light_pos=f32(light_pos), light_power=f32(light_power),
                 ambient=f32(rng.uniform(0.3, 0.45)), room=f32(room),
                 tex_size=int(texs[0].shape[0]))
