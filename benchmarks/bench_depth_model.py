"""Depth networks at their input resolution: forward (batch 1) and forward + backward w.r.t.
all parameters for a 5-frame snippet (the refinement's per-step network cost), for the
gr_jax_small U-Net (96x128) and the gr_jax_base ResNet + convex-upsampling net (192x256).
Target of gr_jax_base: fwd_bwd_snippet_s <= 0.3 s on 2 cores. The load average is printed
with each line: a number measured while load > 1 per core is an upper bound.

The networks' jits use `gr_jax.models.compile.conv_jit` (XLA's CPU convolutions instead of
YNNPACK's); each time is printed with baseline "xla_cpu_defaults": the same function jitted with the
backend's defaults, timed in the same process right after."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
from _common import emit, parser, timed

from gr_jax.models.base_network import BaseNetConfig
from gr_jax.models.compile import conv_compiler_options, conv_jit
from gr_jax.models.depth_model import FlaxDepthNetwork
from gr_jax.models.network import DepthNetConfig

NETWORKS = {"gr_jax_small": DepthNetConfig(), "gr_jax_base": BaseNetConfig()}


def bench(name: str, net: FlaxDepthNetwork, repeats: int) -> None:
    H, W = net.input_size
    params = net.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    snippet = jnp.asarray(rng.random((5, H, W, 3), np.float32))
    target = jnp.asarray(rng.uniform(0.5, 5.0, (5, H, W)).astype(np.float32))

    def loss(p, images):
        return jnp.mean(jnp.abs(jnp.log(net.apply(p, images)) - jnp.log(target)))

    case = f"{name} {H}x{W}"
    n_params = sum(int(np.prod(a.shape)) for a in jax.tree.leaves(params))
    options = conv_compiler_options()
    _, fwd_s = timed(conv_jit(net.apply), params, snippet[:1], repeats=repeats)
    _, fwd_default_s = timed(jax.jit(net.apply), params, snippet[:1], repeats=repeats)
    emit("depth_model", case, "fwd_s", round(fwd_s, 5), "s", params=n_params,
         baseline="xla_cpu_defaults", baseline_value=round(fwd_default_s, 5),
         compiler_options=options,
         loadavg=os.getloadavg())
    grad = jax.value_and_grad(loss)
    compile_s, step_s = timed(conv_jit(grad), params, snippet, repeats=repeats)
    _, step_default_s = timed(jax.jit(grad), params, snippet, repeats=repeats)
    emit("depth_model", f"{case}x5", "compile_s", round(compile_s, 3), "s")
    emit("depth_model", f"{case}x5", "fwd_bwd_snippet_s", round(step_s, 5), "s",
         baseline="xla_cpu_defaults", baseline_value=round(step_default_s, 5),
         compiler_options=options,
         loadavg=os.getloadavg())


def main() -> None:
    args = parser(__doc__).parse_args()
    repeats = 3 if args.quick else 20
    for name, cfg in NETWORKS.items():
        bench(name, FlaxDepthNetwork(cfg), repeats)


if __name__ == "__main__":
    main()
