"""Sequences: the common interface, synthetic benchmark, TUM / EuRoC / ScanNet readers."""

from gr_jax.data.sequence import Frame, InMemorySequence, Sequence, cache_dir

__all__ = ["Frame", "InMemorySequence", "Sequence", "cache_dir"]
