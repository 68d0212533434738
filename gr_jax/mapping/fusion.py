"""`TSDFFusion`: the small stateful driver holding a block-sparse volume and its block map."""

from __future__ import annotations

import trimesh

from gr_jax.mapping.blocks import BlockMap, allocate
from gr_jax.mapping.extract import extract_mesh
from gr_jax.mapping.integration import as_frame, integrate_blocks
from gr_jax.mapping.volume import TSDFVolume, create_volume


class TSDFFusion:
    """Fuse frames with `.integrate(depth, rgb, T_wc, K)`, mesh with `.extract_mesh()`.

    Keyword arguments are those of `create_volume` plus `touch_stride` (allocate blocks from
    every n-th pixel). The pool is updated in place (donated), so `.volume` is the only live
    handle to the map; copy it (`jax.tree.map(jnp.copy, f.volume)`) to keep a snapshot.
    """

    def __init__(self, voxel_size: float = 0.02, truncation: float | None = None, *,
                 touch_stride: int = 1, **volume_kwargs) -> None:
        if touch_stride < 1:
            raise ValueError(f"touch_stride: must be >= 1, got {touch_stride}")
        self.volume: TSDFVolume = create_volume(voxel_size, truncation, **volume_kwargs)
        self.block_map = BlockMap()
        self.touch_stride = int(touch_stride)
        self.frames = 0

    def integrate(self, depth, rgb, T_wc, K) -> None:
        """Fuse depth [H, W] and rgb [H, W, 3] seen from T_wc [4, 4] with K [3, 3] / Intrinsics."""
        depth, rgb, T_wc, K = as_frame(depth, rgb, T_wc, K)
        self.volume, slots, coords, count = allocate(self.volume, self.block_map, depth, T_wc, K,
                                                     self.touch_stride)
        self.volume = integrate_blocks(self.volume, depth, rgb, T_wc, K, slots, coords, count,
                                       donate=True)
        self.frames += 1

    def extract_mesh(self, **kwargs) -> trimesh.Trimesh:
        """Mesh of the fused surface (see `gr_jax.mapping.extract_mesh`)."""
        return extract_mesh(self.volume, **kwargs)

    @property
    def num_blocks(self) -> int:
        """Blocks allocated so far."""
        return len(self.block_map)
