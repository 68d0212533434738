"""Jitted inverse warp + SSIM/L1 photometric error + gradient w.r.t. depth, 128x160, batch 4."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _common import emit, parser, timed

from gr_jax.geometry.image import dssim
from gr_jax.geometry.warp import inverse_warp


def photometric_error(depth, src, tgt, T, K):
    warped, valid = inverse_warp(src, depth, T, K)
    pe = 0.85 * dssim(warped, tgt).mean(-1) + 0.15 * jnp.abs(warped - tgt).mean(-1)
    m = valid.astype(pe.dtype)
    return jnp.sum(pe * m) / jnp.maximum(jnp.sum(m), 1.0)


def main() -> None:
    args = parser(__doc__).parse_args()
    B, H, W = 4, 128, 160
    rng = np.random.default_rng(0)
    src = jnp.asarray(rng.random((B, H, W, 3), np.float32))
    tgt = jnp.asarray(rng.random((B, H, W, 3), np.float32))
    depth = jnp.asarray(rng.uniform(1.0, 5.0, (B, H, W)).astype(np.float32))
    T = np.tile(np.eye(4, dtype=np.float32), (B, 1, 1))
    T[:, 0, 3] = 0.05
    K = jnp.array([[120.0, 0, 79.5], [0, 120.0, 63.5], [0, 0, 1]], jnp.float32)
    step = jax.jit(jax.value_and_grad(photometric_error))
    compile_s, step_s = timed(step, depth, src, tgt, jnp.asarray(T), K,
                              repeats=5 if args.quick else 30)
    case = f"{B}x{H}x{W}"
    emit("geometry", case, "compile_s", round(compile_s, 4), "s")
    emit("geometry", case, "step_s", round(step_s, 5), "s", baseline="kornia-0.9-torch-cpu",
         baseline_value=0.067, baseline_note="peer figure from DESIGN.md, not rerun here")


if __name__ == "__main__":
    main()
