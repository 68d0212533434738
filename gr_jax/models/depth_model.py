"""Depth model inference API: the `DepthNetwork` protocol and `DepthModel` (network + weights).

Plugging another network (converted DPT or Monodepth2 weights): write a class with

- `input_size: tuple[int, int]` — the (height, width) the network runs at;
- `init(key, image_shape) -> params` — a params pytree (image_shape (H, W) or (B, H, W, 3));
- `apply(params, images [B, h, w, 3] float32 RGB in [0, 1]) -> depth [B, h, w]` — metric
  z-depth in metres, > 0 and finite everywhere, pure and jit-able (fold any input
  normalisation, e.g. ImageNet mean/std, and any disparity -> depth conversion into `apply`);
- `param_groups(params) -> pytree of group names` (same structure as params), e.g. 'encoder' /
  'decoder', which `gr_jax.models.groups.freeze(..., labels=...)` uses to freeze a group.

then `DepthModel(network, params)` gives `predict` with resizing, and refinement can train it.
Converted weights go into the params pytree with `flax.serialization`-compatible leaves
(numpy/jax arrays), saved by `gr_jax.models.checkpoint.save`.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import jax
import jax.numpy as jnp

from gr_jax._checks import check_float, check_rank, check_trailing
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.image import resize
from gr_jax.models import checkpoint
from gr_jax.models.base_network import ARCH as BASE_ARCH
from gr_jax.models.base_network import BaseDepthNet, BaseNetConfig
from gr_jax.models.compile import conv_jit
from gr_jax.models.groups import param_group_labels
from gr_jax.models.network import DepthNet, DepthNetConfig

NetConfig = DepthNetConfig | BaseNetConfig

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "models"
DEFAULT_MODEL = "gr_jax_base"  # what users get: the stronger network (192x256)
SMALL_MODEL = "gr_jax_small"  # kept for the tests: 96x128, a fraction of base's cost
MANIFEST_FORMAT = "gr_jax.DepthNet/linen/msgpack"


@runtime_checkable
class DepthNetwork(Protocol):
    """What refinement and `DepthModel` need from a depth network (see the module docstring)."""

    input_size: tuple[int, int]

    def init(self, key: jax.Array, image_shape: tuple[int, ...]) -> Any: ...

    def apply(self, params: Any, images: jax.Array) -> jax.Array: ...

    def param_groups(self, params: Any) -> Any: ...


def net_config_from_dict(d: dict) -> NetConfig:
    """A manifest's / recipe's 'config' dict -> DepthNetConfig (gr_jax_small's U-Net, no 'arch'
    key) or BaseNetConfig (arch 'resnet_convex', gr_jax_base)."""
    if d.get("arch") == BASE_ARCH:
        return BaseNetConfig.from_dict(d)
    return DepthNetConfig.from_dict(d)


class FlaxDepthNetwork:
    """`DepthNetwork` for the gr_jax networks (params {'encoder': ..., 'decoder': ...}):
    `DepthNet` for a DepthNetConfig, `BaseDepthNet` for a BaseNetConfig."""

    def __init__(self, config: NetConfig | None = None):
        self.config = config or DepthNetConfig()
        self.module = (BaseDepthNet(self.config) if isinstance(self.config, BaseNetConfig)
                       else DepthNet(self.config))
        self._init = jax.jit(self.module.init)

    @property
    def input_size(self) -> tuple[int, int]:
        return (self.config.height, self.config.width)

    def init(self, key: jax.Array, image_shape: tuple[int, ...] | None = None):
        """Random parameters; image_shape only fixes the tracing input (default input_size)."""
        h, w = self.input_size if image_shape is None else _height_width(image_shape)
        return self._init(_rbg_key(key), jnp.zeros((1, h, w, 3), jnp.float32))["params"]

    def param_shapes(self):
        """Params pytree of jax.ShapeDtypeStruct (no compilation, no random numbers)."""
        x = jax.ShapeDtypeStruct((1, *self.input_size, 3), jnp.float32)
        return jax.eval_shape(self.module.init, jax.random.PRNGKey(0), x)["params"]

    def apply(self, params, images: jax.Array) -> jax.Array:
        """images [B, H, W, 3] -> depth [B, H, W]."""
        return self.module.apply({"params": params}, images)

    def param_groups(self, params):
        return param_group_labels(params)


def _rbg_key(key: jax.Array) -> jax.Array:
    """The same seed as an RngBitGenerator key: XLA:CPU compiles the network's threefry-based
    initialisers about 4x slower (~40 s for the default net on a loaded 2-core machine)."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    data = jnp.asarray(key, jnp.uint32).reshape(-1)
    return jax.random.wrap_key_data(jnp.resize(data, 4), impl="rbg")


def _height_width(image_shape: tuple[int, ...]) -> tuple[int, int]:
    """(H, W), (H, W, 3) or (B, H, W, 3) -> (H, W)."""
    shape = tuple(int(d) for d in image_shape)
    if len(shape) == 2:
        return shape
    if len(shape) in (3, 4) and shape[-1] == 3:
        return shape[-3], shape[-2]
    raise ValueError(f"image_shape: expected (H, W), (H, W, 3) or (B, H, W, 3), got {shape}")


def resolve(name_or_path: str | os.PathLike) -> tuple[Path, Path]:
    """A model name (shipped under gr_jax/assets/models) or a .msgpack/.json path ->
    (weights, manifest)."""
    p = Path(name_or_path)
    if p.suffix in (".msgpack", ".json") or p.exists():
        stem = p.with_suffix("") if p.suffix in (".msgpack", ".json") else p
    else:
        stem = ASSET_DIR / str(name_or_path)
    weights, manifest = stem.with_suffix(".msgpack"), stem.with_suffix(".json")
    for f in (weights, manifest):
        if not f.is_file():
            shipped = sorted(q.stem for q in ASSET_DIR.glob("*.json"))
            raise FileNotFoundError(f"depth model {name_or_path!r}: {f} not found "
                                    f"(shipped models: {shipped})")
    return weights, manifest


class DepthModel:
    """A depth network with its weights; itself a `DepthNetwork` (delegates init/apply/groups)."""

    def __init__(self, network: DepthNetwork, params, manifest: dict | None = None):
        self.network = network
        self.params = params
        self.manifest = manifest or {}
        self._predict = conv_jit(self._predict_impl)

    @classmethod
    def create(cls, config: NetConfig | None = None, seed: int = 0) -> DepthModel:
        """A randomly initialised gr_jax network (DepthNet, or BaseDepthNet for BaseNetConfig)."""
        net = FlaxDepthNetwork(config)
        return cls(net, net.init(jax.random.PRNGKey(seed)))

    @classmethod
    def load(cls, name_or_path: str | os.PathLike = DEFAULT_MODEL) -> DepthModel:
        """Load a shipped model by name ('gr_jax_small', 'gr_jax_base') or a .msgpack/.json pair
        by path."""
        weights, manifest_path = resolve(name_or_path)
        try:
            manifest = json.loads(manifest_path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"manifest {manifest_path}: not valid JSON ({e})") from e
        if manifest.get("format") != MANIFEST_FORMAT or "config" not in manifest:
            raise ValueError(f"manifest {manifest_path}: expected format {MANIFEST_FORMAT!r} "
                             "with a 'config' entry")
        net = FlaxDepthNetwork(net_config_from_dict(manifest["config"]))
        params = checkpoint.load(weights, net.param_shapes())
        return cls(net, params, manifest)

    def save(self, path: str | os.PathLike, **manifest_fields) -> tuple[Path, Path]:
        """Write <path>.msgpack and <path>.json (manifest: format, config, + manifest_fields)."""
        if not isinstance(self.network, FlaxDepthNetwork):
            raise ValueError("save: only FlaxDepthNetwork models have a manifest format")
        stem = Path(path).with_suffix("")
        manifest = {**self.manifest, **manifest_fields, "format": MANIFEST_FORMAT,
                    "config": dataclasses.asdict(self.network.config)}
        weights = checkpoint.save(stem.with_suffix(".msgpack"), self.params)
        manifest_path = stem.with_suffix(".json")
        manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
        self.manifest = manifest
        return weights, manifest_path

    @property
    def input_size(self) -> tuple[int, int]:
        return self.network.input_size

    def init(self, key: jax.Array, image_shape: tuple[int, ...] | None = None):
        return self.network.init(key, image_shape)

    def apply(self, params, images: jax.Array) -> jax.Array:
        return self.network.apply(params, images)

    def param_groups(self, params=None):
        return self.network.param_groups(self.params if params is None else params)

    def to_input(self, images: jax.Array, intrinsics: Intrinsics | None = None):
        """images [B, H, W, 3] -> (images [B, h, w, 3] at input_size, rescaled intrinsics)."""
        check_rank("images", images, (4,))
        check_trailing("images", images, (3,))
        h, w = self.input_size
        if images.shape[1:3] == (h, w):
            return jnp.asarray(images, jnp.float32), intrinsics
        return resize(jnp.asarray(images, jnp.float32), (w, h), intrinsics)

    def _predict_impl(self, params, images: jax.Array) -> jax.Array:
        B, H, W, _ = images.shape
        x, _ = self.to_input(images)
        depth = self.network.apply(params, x)
        if depth.shape[1:] != (H, W):
            depth = resize(depth[..., None], (W, H))[0][..., 0]
        return depth

    def predict(self, images, params=None) -> jax.Array:
        """images [B, H, W, 3] float RGB in [0, 1], any H, W -> depth [B, H, W] metres (jitted)."""
        check_rank("images", images, (4,))
        check_trailing("images", images, (3,))
        check_float("images", images)
        return self._predict(self.params if params is None else params, jnp.asarray(images))
