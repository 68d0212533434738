"""End to end: fusing ground-truth depth of a clip reconstructs the scene (F-score@5cm >= 0.9).

The ground-truth mesh includes surfaces no frame saw, so completeness / recall are scored on the
ground-truth samples visible in the fused frames (`mesh_metrics(..., views=...)`); accuracy /
precision use the whole ground-truth mesh.
"""

import numpy as np
import pytest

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
    # 100k samples on the ~65 m^2 room: ~2.5 cm apart, well below tau.
    m = mesh_metrics(mesh, scene.mesh(), tau=0.05, num_points=100_000,
                     views=(np.stack(depths), poses, K))
    assert m["fscore"] >= 0.9, m
    assert m["accuracy"] < 0.03 and m["completeness"] < 0.03, m
    # vertex colours follow the scene's colour at the vertex
    got = mesh.visual.vertex_colors[:, :3] / 255.0
    assert np.median(np.abs(got - box.colour_at(mesh.vertices))) < 0.03


@pytest.mark.slow
def test_rendered_synthetic_clip_fscore():
    """A clip of the synthetic renderer (train split: never tuned on test) against scene_mesh."""
    from gr_jax.data.synthetic import load_sequence

    seq = load_sequence("train", "room_000", width=96, height=72, num_frames=20, cache=False,
                        progress=False)
    frames = [seq[i] for i in range(len(seq))]
    fusion = TSDFFusion(0.05)
    for f in frames:
        fusion.integrate(f.depth, f.rgb, f.T_wc, seq.intrinsics)
    views = (np.stack([f.depth for f in frames]), np.stack([f.T_wc for f in frames]),
             seq.intrinsics.K)
    m = mesh_metrics(fusion.extract_mesh(), seq.gt_mesh, tau=0.05, views=views)
    assert m["fscore"] >= 0.9, m
