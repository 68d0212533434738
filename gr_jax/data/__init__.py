"""Sequences: the common interface, synthetic benchmark, TUM / EuRoC / ScanNet / image-folder
readers."""

from gr_jax.data.open import open_sequence
from gr_jax.data.sequence import Frame, InMemorySequence, Sequence, SliceSequence, cache_dir

__all__ = ["Frame", "InMemorySequence", "Sequence", "SliceSequence", "cache_dir",
           "open_sequence"]
