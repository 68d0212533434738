"""The scene as ground-truth geometry: a trimesh mesh and a sampled surface point cloud."""

from __future__ import annotations

import numpy as np
import trimesh

from gr_jax.data.synthetic.primitives import BOX, CYLINDER, PLANE, SPHERE, Scene, kind_of


def _transform(rot: np.ndarray, center: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rot, center
    return T


def scene_mesh(scene: Scene, sections: int = 48) -> trimesh.Trimesh:
    """All active primitives as one mesh (room faces inward; curved surfaces tessellated)."""
    center = np.asarray(scene.center, np.float64)
    rot = np.asarray(scene.rot, np.float64)
    size = np.asarray(scene.size, np.float64)
    parts = []
    for i in np.nonzero(np.asarray(scene.active))[0]:
        kind = int(kind_of(i))
        T = _transform(rot[i], center[i])
        if kind == PLANE:
            a, b = size[i, :2]
            v = np.array([[-a, -b, 0], [a, -b, 0], [a, b, 0], [-a, b, 0]], np.float64)
            m = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
        elif kind == BOX:
            m = trimesh.creation.box(extents=2 * size[i])
        elif kind == CYLINDER:
            m = trimesh.creation.cylinder(radius=size[i, 0], height=2 * size[i, 2],
                                          sections=sections)
        elif kind == SPHERE:
            m = trimesh.creation.icosphere(subdivisions=3, radius=size[i, 0])
        m.apply_transform(T)
        parts.append(m)
    return trimesh.util.concatenate(parts)


def scene_point_cloud(scene: Scene, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform surface samples: (points [count, 3], normals [count, 3]) float64."""
    mesh = scene_mesh(scene)
    points, faces = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points), np.asarray(mesh.face_normals[faces])
