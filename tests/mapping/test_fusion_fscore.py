"""End to end: fusing ground-truth depth of a clip reconstructs the scene (F-score@5cm >= 0.9).

The ground-truth mesh includes surfaces no frame saw, so completeness / recall are scored on the
ground-truth samples visible in the fused frames (`mesh_metrics(..., views=...)`); accuracy /
precision use the whole ground-truth mesh.
"""

import numpy as np

from gr_jax.eval.mesh_metrics import mesh_metrics
from gr_jax.mapping import TSDFFusion
from gr_jax.mapping import testing as box


def test_box_room_clip_fscore():
    scene = box.BoxRoom()
    W, H = 96, 72
    K = box.intrinsics(W, H)
    poses = box.orbit(scene, 16)
    fusion = TSDFFusion(0.05, capacity=1024)
    depths = []
    for T in poses:
        depth, rgb = box.render(scene, K, T, W, H)
        fusion.integrate(depth, rgb, T, K)
        depths.append(depth)
    mesh = fusion.extract_mesh()
    m = mesh_metrics(mesh, scene.mesh(), tau=0.05, num_points=30_000,
                     views=(np.stack(depths), poses, K))
    assert m["fscore"] >= 0.9, m
    assert m["accuracy"] < 0.03 and m["completeness"] < 0.03, m
    # vertex colours follow the scene's colour at the vertex
    got = mesh.visual.vertex_colors[:, :3] / 255.0
    assert np.median(np.abs(got - box.colour_at(mesh.vertices))) < 0.03
