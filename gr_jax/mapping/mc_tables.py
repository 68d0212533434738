"""Marching-cubes tables, derived at import from the cube's faces (no hand-typed table).

Corner i of a cube sits at offset (i & 1, (i >> 1) & 1, (i >> 2) & 1); bit i of a cube's
configuration is set when corner i is inside (TSDF < 0). On each face the sign-changing edges
are joined into segments; a face with four changes joins each inside corner's two edges (the
outside region stays connected). The rule reads only the face's four corners, so the two cubes
sharing a face draw the same segments there and the mesh has no cracks. The segments of a cube
close into loops, fanned into triangles wound so that normals point to the outside (TSDF > 0).
"""

from __future__ import annotations

import functools

import numpy as np

CORNERS = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], np.int64)
# Edge e joins corners EDGES[e] = (a, b), b = a + one axis step; EDGE_AXIS[e] is that axis.
EDGES = np.array([(a, a | (1 << ax)) for a in range(8) for ax in range(3) if not a >> ax & 1],
                 np.int64)
EDGE_AXIS = np.array([int(np.log2(b - a)) for a, b in EDGES], np.int64)
_EDGE_OF = {tuple(sorted(e)): i for i, e in enumerate(EDGES.tolist())}


def _faces() -> list[list[int]]:
    """The six faces as cycles of four corners."""
    faces = []
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        for side in (0, 1):
            base = side << ax
            faces.append([base, base | 1 << u, base | 1 << u | 1 << v, base | 1 << v])
    return faces


def _segments(config: int) -> list[tuple[int, int]]:
    """Edge pairs (segments) drawn on the cube's faces for one configuration."""
    inside = [config >> i & 1 for i in range(8)]
    segs = []
    for face in _faces():
        ring = [_EDGE_OF[tuple(sorted((face[k], face[(k + 1) % 4])))] for k in range(4)]
        cross = [k for k in range(4) if inside[face[k]] != inside[face[(k + 1) % 4]]]
        if len(cross) == 2:
            segs.append((ring[cross[0]], ring[cross[1]]))
        elif len(cross) == 4:
            # Edge k leaves corner k+1 and edge k+1 leaves it too: pair around inside corners.
            for k in range(4):
                if inside[face[(k + 1) % 4]]:
                    segs.append((ring[k], ring[(k + 1) % 4]))
    return segs


def _loops(segs: list[tuple[int, int]]) -> list[list[int]]:
    """Closed loops of edges from segments (every crossed edge lies on exactly two)."""
    nbrs: dict[int, list[int]] = {}
    for a, b in segs:
        nbrs.setdefault(a, []).append(b)
        nbrs.setdefault(b, []).append(a)
    loops, seen = [], set()
    for start in nbrs:
        if start in seen:
            continue
        loop, prev, cur = [], None, start
        while True:
            loop.append(cur)
            seen.add(cur)
            nxt = nbrs[cur][0] if nbrs[cur][0] != prev else nbrs[cur][1]
            if nxt == start:
                break
            prev, cur = cur, nxt
        loops.append(loop)
    return loops


def _oriented(loop: list[int], config: int) -> list[int]:
    """The loop wound so its area vector points from inside corners to outside ones."""
    mid = CORNERS[EDGES].mean(1)
    p = mid[loop]
    area = np.sum(np.cross(p - p.mean(0), np.roll(p, -1, 0) - p.mean(0)), 0)
    out = np.zeros(3)
    for e in loop:
        a, b = EDGES[e]
        out += (CORNERS[b] - CORNERS[a]) * (1 if config >> a & 1 else -1)
    return loop if area @ out > 0 else loop[::-1]


@functools.lru_cache(maxsize=1)
def triangle_table() -> tuple[np.ndarray, np.ndarray]:
    """(tris [256, T, 3] int64 edge indices (-1 = none), count [256]) for every configuration."""
    rows = []
    for config in range(256):
        tris = []
        for loop in _loops(_segments(config)):
            loop = _oriented(loop, config)
            tris += [(loop[0], loop[k], loop[k + 1]) for k in range(1, len(loop) - 1)]
        rows.append(tris)
    T = max(len(r) for r in rows)
    table = np.full((256, T, 3), -1, np.int64)
    for config, tris in enumerate(rows):
        if tris:
            table[config, : len(tris)] = tris
    return table, np.array([len(r) for r in rows], np.int64)
