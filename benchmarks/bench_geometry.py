"""Jitted inverse warp + SSIM/L1 photometric error + gradient w.r.t. depth, 128x160, batch 4."""

from __future__ import annotations

import time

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
    base, note = kornia_step_s(np.asarray(depth), np.asarray(src), np.asarray(tgt), T,
                               np.asarray(K), repeats=5 if args.quick else 30)
    extra = {"baseline_note": note} if note else {}
    emit("geometry", case, "step_s", round(step_s, 5), "s", baseline="kornia",
         baseline_value=base, **extra)


def kornia_step_s(depth, src, tgt, T, K, repeats):
    """Same step in kornia on PyTorch CPU (extra `bench`); (seconds, note)."""
    try:
        import kornia
        import torch
    except ImportError as e:
        return None, f"kornia/torch not installed ({e.name}); pip install -e '.[bench]'"
    torch.set_num_threads(2)
    d = torch.tensor(depth)[:, None].requires_grad_(True)
    s = torch.tensor(src).permute(0, 3, 1, 2)
    t = torch.tensor(tgt).permute(0, 3, 1, 2)
    Tt = torch.tensor(T)
    Kt = torch.tensor(K)[None].expand(len(depth), 3, 3)

    def step():
        d.grad = None
        warped = kornia.geometry.depth.warp_frame_depth(s, d, Tt, Kt)
        ssim = kornia.metrics.ssim(warped, t, 3, padding="valid").mean(1)
        pe = 0.85 * torch.clamp((1 - ssim) / 2, 0, 1).mean() + 0.15 * (warped - t).abs().mean()
        pe.backward()
        return pe

    step()
    t0 = time.perf_counter()
    for _ in range(repeats):
        step()
    return round((time.perf_counter() - t0) / repeats, 5), f"kornia {kornia.__version__}"


if __name__ == "__main__":
    main()
