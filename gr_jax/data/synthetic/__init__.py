"""Synthetic indoor benchmark: procedural rooms, a JAX ray caster, real and procedural camera
motion, IMU, named deterministic splits (see `splits`)."""

from gr_jax.data.synthetic.dataset import SyntheticSequence, load_sequence, synthetic_intrinsics
from gr_jax.data.synthetic.mesh import scene_mesh, scene_point_cloud
from gr_jax.data.synthetic.primitives import Scene
from gr_jax.data.synthetic.renderer import render
from gr_jax.data.synthetic.scenes import make_scene
from gr_jax.data.synthetic.splits import list_sequences

__all__ = ["Scene", "SyntheticSequence", "list_sequences", "load_sequence", "make_scene",
           "render", "scene_mesh", "scene_point_cloud", "synthetic_intrinsics"]
