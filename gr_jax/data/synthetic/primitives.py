"""The scene pytree the renderer consumes: padded analytic primitives, textures, lights.

Primitives are stored in one table ordered by kind: the room's 6 inward-facing planes, then
`N_BOXES` oriented boxes, `N_CYLINDERS` vertical cylinders, `N_SPHERES` spheres. Unused slots are
inactive, so every scene has the same array shapes and the renderer compiles once.
Per primitive: `center` [P, 3], `rot` [P, 3, 3] (columns: local axes in world), `size` [P, 3]
(box half-extents; cylinder (r, r, half-height); sphere (r, r, r); plane half-extents, 0),
`uv_scale` [P] (metres per texture tile) and material = primitive index.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

N_PLANES = 6
N_BOXES = 24
N_CYLINDERS = 4
N_SPHERES = 3
N_PRIMS = N_PLANES + N_BOXES + N_CYLINDERS + N_SPHERES
N_LIGHTS = 3

PLANE, BOX, CYLINDER, SPHERE = 0, 1, 2, 3
KIND_START = {PLANE: 0, BOX: N_PLANES, CYLINDER: N_PLANES + N_BOXES,
              SPHERE: N_PLANES + N_BOXES + N_CYLINDERS}
KIND_COUNT = {PLANE: N_PLANES, BOX: N_BOXES, CYLINDER: N_CYLINDERS, SPHERE: N_SPHERES}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Scene:
    """A room: primitive table, packed mip-mapped textures (one per primitive), point lights.

    texels: [T] int32, RGB packed by `shading.pack_rgb`; tex_offset: [P, L] start of each mip
    level.
    """

    center: jax.Array
    rot: jax.Array
    size: jax.Array
    active: jax.Array
    uv_scale: jax.Array
    texels: jax.Array
    tex_offset: jax.Array
    light_pos: jax.Array
    light_power: jax.Array
    ambient: jax.Array
    room: jax.Array
    tex_size: int = dataclasses.field(metadata=dict(static=True))


def kind_of(index: np.ndarray) -> np.ndarray:
    """Primitive kind (PLANE, BOX, CYLINDER, SPHERE) of table indices."""
    index = np.asarray(index)
    return ((index >= KIND_START[BOX]).astype(np.int32) + (index >= KIND_START[CYLINDER])
            + (index >= KIND_START[SPHERE]))


def room_planes(room: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inward planes of the room [0, Lx] x [0, Ly] x [0, Lz]: center [6,3], rot [6,3,3], size [6,3].

    Order: floor, ceiling, wall x=0, wall x=Lx, wall y=0, wall y=Ly; local z is the inward normal.
    """
    lx, ly, lz = (float(v) for v in room)
    axes = [  # (a, b, n) with a x b = n
        ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
        ((1, 0, 0), (0, -1, 0), (0, 0, -1)),
        ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
        ((0, -1, 0), (0, 0, 1), (-1, 0, 0)),
        ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
        ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
    ]
    centers = [(lx / 2, ly / 2, 0), (lx / 2, ly / 2, lz), (0, ly / 2, lz / 2),
               (lx, ly / 2, lz / 2), (lx / 2, 0, lz / 2), (lx / 2, ly, lz / 2)]
    sizes = [(lx / 2, ly / 2, 0), (lx / 2, ly / 2, 0), (ly / 2, lz / 2, 0), (ly / 2, lz / 2, 0),
             (lx / 2, lz / 2, 0), (lx / 2, lz / 2, 0)]
    rot = np.stack([np.stack([np.array(a), np.array(b), np.array(n)], axis=1)
                    for a, b, n in axes]).astype(np.float64)
    return np.asarray(centers, np.float64), rot, np.asarray(sizes, np.float64)


def primitive_sdf(center: np.ndarray, rot: np.ndarray, size: np.ndarray, kind: np.ndarray,
                  points: np.ndarray) -> np.ndarray:
    """Signed distance [N, P] of points [N, 3] to each primitive (planes: distance to the wall)."""
    local = np.einsum("pji,npj->npi", rot, points[:, None, :] - center[None])
    box_q = np.abs(local) - size[None]
    box = (np.linalg.norm(np.maximum(box_q, 0), axis=-1)
           + np.minimum(box_q.max(axis=-1), 0))
    radial = np.linalg.norm(local[..., :2], axis=-1)
    cyl_q = np.stack([radial - size[None, :, 0], np.abs(local[..., 2]) - size[None, :, 2]], -1)
    cyl = (np.linalg.norm(np.maximum(cyl_q, 0), axis=-1) + np.minimum(cyl_q.max(axis=-1), 0))
    sph = np.linalg.norm(local, axis=-1) - size[None, :, 0]
    plane = local[..., 2]
    out = np.choose(np.broadcast_to(kind[None], plane.shape), [plane, box, cyl, sph])
    return out


def scene_clearance(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Distance [N] from points [N, 3] to the nearest active surface (negative inside a solid)."""
    active = np.asarray(scene.active)
    idx = np.nonzero(active)[0]
    d = primitive_sdf(np.asarray(scene.center, np.float64)[idx],
                      np.asarray(scene.rot, np.float64)[idx],
                      np.asarray(scene.size, np.float64)[idx], kind_of(idx),
                      np.asarray(points, np.float64))
    return d.min(axis=1)
