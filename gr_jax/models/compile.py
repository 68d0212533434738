"""Compile options for the jits whose cost is a depth network's convolutions.

XLA's CPU backend hands convolutions to YNNPACK by default (jaxlib 0.10). For the gr_jax
networks that path is slow on the backward pass: a weight gradient of the base decoder's 3x3
fuse conv (56 -> 24 channels at 1/4 resolution) took 49 ms of a 430 ms snippet step, where the
same FLOPs through XLA's own convolution take a fifth of that. Turning YNNPACK fusions off for
these jits only (`xla_cpu_experimental_ynn_fusion_type` empty) took the base network's 5-frame
forward + backward from 0.37-0.39 s to 0.20-0.26 s (`benchmarks/bench_depth_model.py`), and a
refinement step to about 0.5x (keyframe) and 0.63x (per-frame) of its time
(`benchmarks/bench_refine.py`). It is not a process-wide flag: the TSDF bench ran slower without
YNNPACK in one (loaded) measurement, and the SLAM and BA kernels keep the backend's defaults
they were measured with.

`GR_JAX_CONV_DEFAULTS=1` in the environment keeps the backend's defaults for these jits too. On
a backend other than the CPU, or an XLA that does not know the option, the options are empty.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable

import jax
import jax.numpy as jnp

ENV_KEEP_DEFAULTS = "GR_JAX_CONV_DEFAULTS"
CPU_CONV_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


@functools.cache
def conv_compiler_options() -> dict[str, str]:
    """The compile options `conv_jit` passes: `CPU_CONV_OPTIONS` on the CPU backend when XLA
    accepts them, else {} (decided once per process, on first use)."""
    if os.environ.get(ENV_KEEP_DEFAULTS, "") == "1" or jax.default_backend() != "cpu":
        return {}
    try:  # an XLA without the option rejects it at compile time with a clean error
        probe = jax.jit(lambda x: x + 1, compiler_options=CPU_CONV_OPTIONS)
        probe(jnp.zeros(())).block_until_ready()
    except Exception:  # noqa: BLE001 - any rejection means: keep the defaults
        return {}
    return dict(CPU_CONV_OPTIONS)


def conv_jit(fun: Callable, **jit_kwargs) -> Callable:
    """`jax.jit(fun, **jit_kwargs)` with `conv_compiler_options()`; for functions whose cost is
    convolutions (network apply, its gradient, a training or refinement step)."""
    return jax.jit(fun, compiler_options=conv_compiler_options() or None, **jit_kwargs)
