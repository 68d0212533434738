"""Online depth refinement (paper Sec. 3.2, Alg. 1): queues, snippets, the jitted step, driver."""

from gr_jax.refine.inputs import RefineFrame, oracle_frames, trajectory_frames
from gr_jax.refine.queues import Snippet, SnippetQueues, translation_between
from gr_jax.refine.refiner import OnlineRefiner
from gr_jax.refine.step import RefineState, SnippetBatch, make_batch, make_train_step

__all__ = ["OnlineRefiner", "RefineFrame", "RefineState", "Snippet", "SnippetBatch",
           "SnippetQueues", "make_batch", "make_train_step", "oracle_frames",
           "trajectory_frames", "translation_between"]
