"""Global mapping: block-sparse TSDF fusion in JAX, marching-cubes mesh extraction, export.

The two verbs: `integrate(volume, depth, rgb, T_wc, K) -> volume` and `extract_mesh(volume)`;
`TSDFFusion` is the stateful driver that updates the pool in place, evicts far blocks when it
is full and extracts the mesh incrementally.
"""

from gr_jax.mapping.extract import extract_mesh, save_mesh
from gr_jax.mapping.fusion import TSDFFusion
from gr_jax.mapping.integration import integrate, integrate_step
from gr_jax.mapping.volume import (
    DenseTSDF,
    TSDFVolume,
    bounds_from_frames,
    create_dense,
    create_volume,
)

__all__ = [
    "DenseTSDF",
    "TSDFFusion",
    "TSDFVolume",
    "bounds_from_frames",
    "create_dense",
    "create_volume",
    "extract_mesh",
    "integrate",
    "integrate_step",
    "save_mesh",
]
