"""Supervised pretraining of the depth network on the synthetic `train` split (resumable).

Frames are rendered at the network resolution once and held in memory (uint8 RGB, float32
depth). Each step: augment (photometric + flips) -> DepthNet -> SILog + L1-log + gradient
matching -> AdamW with warmup + cosine LR. Validation AbsRel on `val` every epoch; training
state checkpointed every `checkpoint_every` steps to OUT/state.msgpack; the final model goes
to OUT/<name>.msgpack + OUT/<name>.json with its metrics on `val` and every `test` sequence.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import mmap
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from gr_jax.models import checkpoint
from gr_jax.models.augment import AugmentConfig, augment
from gr_jax.models.base_network import BaseNetConfig
from gr_jax.models.checkpoint import TrainState
from gr_jax.models.compile import conv_jit
from gr_jax.models.depth_model import (
    SMALL_MODEL,
    DepthModel,
    FlaxDepthNetwork,
    net_config_from_dict,
)
from gr_jax.models.evaluate import evaluate_sequence, metrics_pair, predict_frames
from gr_jax.models.network import DepthNetConfig
from gr_jax.models.supervised_loss import pretrain_loss

TRAIN_DATA = ("synthetic", "randomized", "mixed")
EMA_FILE = "ema_params.msgpack"  # ema_decay > 0: the averaged weights
BEST_INFO = "best_params.json"  # select_best: which step-named parameter file is the best
_NO_BEST = {"step": None, "score": None, "file": None}


@dataclasses.dataclass(frozen=True)
class PretrainConfig:
    """Data, loss and optimiser settings of one pretraining run."""

    net: DepthNetConfig | BaseNetConfig = DepthNetConfig()
    augment: AugmentConfig = AugmentConfig()
    steps: int = 3000
    batch_size: int = 8
    lr: float = 1e-3
    end_lr_ratio: float = 0.02
    warmup_steps: int = 200
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    silog_weight: float = 1.0
    l1_log_weight: float = 1.0
    grad_weight: float = 0.5
    silog_lambda: float = 0.85
    grad_scales: int = 4
    # "synthetic": the 48-room train split; "randomized": domain-randomised rooms
    # (gr_jax.data.synthetic.randomize; train_sequences rooms of train_frames views each).
    train_data: str = "synthetic"
    # "mixed": both, the randomised rooms plus every room of the train split
    # (mixed_split_frames frames each)
    train_sequences: int = 0  # 0: every sequence of list_sequences("train")
    # randomised rooms start at this index (a later stage can train on rooms no earlier one saw)
    train_first: int = 0
    train_frames: int = 80  # frames rendered per train sequence
    mixed_split_frames: int = 80
    # a model (name or path) whose weights start the run instead of cfg.seed's: the same
    # network, or a base network grown deeper (more blocks per stage, nothing else changed;
    # the new blocks start as identities, so step 0 computes the start model's function)
    init_from: str = ""
    # validate every val_every steps (0: once per epoch); select_best: export the parameters
    # with the lowest val raw + median-scaled AbsRel (each the mean over the val sequences,
    # each sequence weighing the same) instead of the last step's
    val_every: int = 0
    select_best: bool = False
    # > 0: an exponential moving average of the weights (Polyak averaging) with this decay,
    # its warm-up as TensorFlow's ExponentialMovingAverage(num_updates): decay
    # min(ema_decay, (1 + n) / (10 + n)) at the n-th step of the run. Validation, select_best
    # and the exported model use the average; history also logs the live weights
    # ("live_val_abs_rel*"). Kept in OUT/ema_params.msgpack next to the state; a resumed run
    # without that file (one started without EMA) starts the average at its current weights
    ema_decay: float = 0.0
    val_stride: int = 5
    test_stride: int = 5
    seed: int = 0
    checkpoint_every: int = 500

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PretrainConfig:
        d = dict(d)
        net = net_config_from_dict(d.pop("net", {}))
        aug = AugmentConfig(**d.pop("augment", {}))
        names = {f.name for f in dataclasses.fields(cls)}
        if set(d) - names:
            raise ValueError(f"PretrainConfig: unknown keys {sorted(set(d) - names)}")
        cfg = cls(net=net, augment=aug, **d)
        if cfg.train_data not in TRAIN_DATA:
            raise ValueError(f"train_data: expected one of {TRAIN_DATA}, got {cfg.train_data!r}")
        if not 0.0 <= cfg.ema_decay < 1.0:
            raise ValueError(f"ema_decay: expected in [0, 1) (0: off), got {cfg.ema_decay}")
        if cfg.train_first < 0:
            raise ValueError(f"train_first: need >= 0, got {cfg.train_first}")
        if cfg.train_data in ("randomized", "mixed") and cfg.train_sequences < 1:
            raise ValueError(f"train_data {cfg.train_data!r} needs train_sequences >= 1 "
                             "(rooms)")
        return cfg


def make_optimizer(cfg: PretrainConfig) -> optax.GradientTransformation:
    """Global-norm clipping + AdamW on a warmup-then-cosine learning rate."""
    schedule = optax.warmup_cosine_decay_schedule(
        0.0, cfg.lr, min(cfg.warmup_steps, cfg.steps - 1), max(cfg.steps, 2),
        end_value=cfg.lr * cfg.end_lr_ratio)
    return optax.chain(optax.clip_by_global_norm(cfg.grad_clip),
                       optax.adamw(schedule, weight_decay=cfg.weight_decay))


def init_state(cfg: PretrainConfig, network: FlaxDepthNetwork,
               optimizer: optax.GradientTransformation) -> TrainState:
    """Fresh parameters and optimiser state from cfg.seed."""
    k_init, k_train = jax.random.split(jax.random.PRNGKey(cfg.seed))
    params = network.init(k_init)
    return TrainState(params, optimizer.init(params), jnp.asarray(0, jnp.int32), k_train)


def make_train_step(cfg: PretrainConfig, network: FlaxDepthNetwork,
                    optimizer: optax.GradientTransformation):
    """Jitted (state, rgb uint8 [B, H, W, 3], depth [B, H, W]) -> (state, {loss terms})."""
    loss_kw = dict(max_depth=cfg.net.max_depth, silog_weight=cfg.silog_weight,
                   l1_log_weight=cfg.l1_log_weight, grad_weight=cfg.grad_weight,
                   silog_lambda=cfg.silog_lambda, grad_scales=cfg.grad_scales)

    def loss_fn(params, images, depth):
        return pretrain_loss(network.apply(params, images), depth, **loss_kw)

    @conv_jit
    def step(state: TrainState, rgb: jax.Array, depth: jax.Array):
        rng, key = jax.random.split(state.rng)
        images, depth = augment(key, rgb.astype(jnp.float32) / 255.0, depth, cfg.augment)
        (loss, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(
            state.params, images, depth)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return TrainState(params, opt_state, state.step + 1, rng), {"loss": loss, **parts}

    return step


@functools.lru_cache(maxsize=4)
def training_functions(cfg: PretrainConfig):
    """(network, optimizer, jitted train step, jitted apply) for cfg, built once per process so
    a resumed or repeated run in the same process reuses the compiled step."""
    network = FlaxDepthNetwork(cfg.net)
    optimizer = make_optimizer(cfg)
    return network, optimizer, make_train_step(cfg, network, optimizer), conv_jit(network.apply)


# what a resumed run cannot change: its network, its data and their order
RESUME_FIXED = ("net", "train_data", "train_sequences", "train_first", "train_frames",
                "mixed_split_frames", "batch_size", "seed", "init_from")


def with_overrides(cfg: PretrainConfig, overrides: dict, resume: bool = False) -> PretrainConfig:
    """cfg with `overrides` merged in (nested dicts for net / augment), validated as a recipe."""
    fixed = sorted(set(overrides) & set(RESUME_FIXED)) if resume else []
    if fixed:
        raise ValueError(f"a resumed run keeps {fixed} (they define its state and data); start "
                         "a new run for that")
    d = cfg.to_dict()
    for k, v in overrides.items():
        if isinstance(d.get(k), dict) and isinstance(v, dict):
            d[k] = {**d[k], **{kk: _like(d[k].get(kk), vv, f"{k}.{kk}") for kk, vv in v.items()}}
        else:
            d[k] = _like(d.get(k), v, k)
    return PretrainConfig.from_dict(d)


def _like(current, value, key: str):
    """value as the type of the setting's current value (YAML reads `2e-4` as a string)."""
    if isinstance(current, bool) or current is None or isinstance(value, type(current)):
        return value
    if isinstance(current, (int, float)):
        try:
            return type(current)(float(value)) if isinstance(current, float) else int(value)
        except (TypeError, ValueError):
            raise ValueError(f"{key}: expected a number, got {value!r}") from None
    return value


@jax.jit
def ema_update(ema, params, n: jax.Array, decay: float):
    """The moving average after the n-th update (n counts from 0 within a run):
    ema * d + params * (1 - d) with d = min(decay, (1 + n) / (10 + n))."""
    n = jnp.asarray(n, jnp.float32)
    d = jnp.minimum(decay, (1.0 + n) / (10.0 + n))
    return jax.tree.map(lambda e, p: e * d + p * (1.0 - d), ema, params)


def batch_indices(num_frames: int, batch_size: int, step: int, seed: int) -> np.ndarray:
    """Frame indices of a step: epoch e = a permutation from (seed, e), cut into batches."""
    per_epoch = num_frames // batch_size
    epoch, j = divmod(step, per_epoch)
    perm = np.random.default_rng([seed, epoch]).permutation(num_frames)
    return perm[j * batch_size:(j + 1) * batch_size]


def load_frames(source, split: str, names: list[str], height: int, width: int,
                num_frames: int | None, stride: int = 1, desc: str = "") -> tuple:
    """Render/load every stride-th frame of the named sequences at (height, width):
    (rgb uint8 [N, H, W, 3], depth float32 [N, H, W]).

    Each sequence's frames are written into arrays of its own in anonymous memory maps, and
    these are copied into the outputs one at a time, each unmapped as soon as it is copied:
    the peak is the data once plus about a sequence (its chunk and the source's own copy).
    Per-sequence arrays from the C heap were freed too, but stayed resident: the run that
    loaded 1648 rooms at 256x192 (10 GB of frames) sat at 19.7 GB, 8.4 GB of it heap the
    allocator did not hand back (one live allocation above freed ones pins them), and was
    killed for memory."""
    rgb, depth = [], []
    kw = {} if num_frames is None else {"num_frames": num_frames}
    for name in tqdm(names, desc=desc or f"loading {split}", disable=len(names) < 2):
        seq = source.load_sequence(split, name, width=width, height=height, **kw)
        idx = range(0, len(seq), stride)
        for k, i in enumerate(idx):
            f = seq[i]
            if f.depth is None:
                raise ValueError(f"{split}/{name}: frame {i} has no ground-truth depth")
            d = np.shape(f.depth)
            if k == 0:  # the source's frame shape (height x width)
                rgb.append(_mapped_empty((len(idx), *d, 3), np.uint8))
                depth.append(_mapped_empty((len(idx), *d), np.float32))
            if d != depth[-1].shape[1:] or np.shape(f.rgb) != rgb[-1].shape[1:]:
                raise ValueError(f"{split}/{name}: frame {i} is {np.shape(f.rgb)} / {d}, the "
                                 f"sequence's first {rgb[-1].shape[1:]} / {depth[-1].shape[1:]}")
            rgb[-1][k] = np.clip(np.rint(np.asarray(f.rgb) * 255.0), 0, 255)
            depth[-1][k] = f.depth
            f = None  # a frame can be a view of its sequence's arrays: let the sequence go
        seq = None
    if not rgb:
        raise ValueError(f"split {split!r}: no frames in {names}")
    return _concatenate_freeing(rgb), _concatenate_freeing(depth)


def _mapped_empty(shape: tuple, dtype) -> np.ndarray:
    """np.empty(shape, dtype) in an anonymous memory map of its own: given back to the system
    when the array goes (malloc keeps arrays of a few MB in its heap)."""
    n = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if n == 0 or not hasattr(mmap, "MAP_PRIVATE"):  # (no POSIX mmap flags: Windows)
        return np.empty(shape, dtype)
    # private (the default is shared memory: no huge pages, slower faults, one mapping each)
    m = mmap.mmap(-1, n, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    if hasattr(mmap, "MADV_HUGEPAGE"):
        m.madvise(mmap.MADV_HUGEPAGE)
    return np.frombuffer(m, dtype).reshape(shape)


def _concatenate_freeing(chunks: list[np.ndarray]) -> np.ndarray:
    """np.concatenate(chunks) that empties the list as it copies (the output's pages are
    written, so taken, as the chunks are released); a single chunk is returned as it is."""
    if any(c.shape[1:] != chunks[0].shape[1:] for c in chunks):
        raise ValueError(f"frames of different sizes: {sorted({c.shape[1:] for c in chunks})}")
    if len(chunks) == 1:
        return chunks.pop()
    out = np.empty((sum(len(c) for c in chunks),) + chunks[0].shape[1:], chunks[0].dtype)
    at = 0
    chunks.reverse()
    while chunks:
        c = chunks.pop()
        out[at:at + len(c)] = c
        at += len(c)
        del c
    return out


def validate(apply, params, rgb: np.ndarray, depth: np.ndarray,
             net: DepthNetConfig | BaseNetConfig) -> dict:
    """Metrics (raw and median-scaled) of apply(params, images) on frames at network size."""
    pred = predict_frames(lambda x: apply(params, x), rgb)
    return metrics_pair(pred, depth, net.min_depth, net.max_depth)


def validate_split(apply, params, frames: dict[str, tuple], net) -> dict:
    """AbsRel of apply(params, .) on each val sequence's frames ({name: (rgb, depth)}):
    {"abs_rel", "abs_rel_median"}: the means over sequences, each sequence weighing the same
    however many frames it has, and "sequences": {name: [raw, median-scaled]}."""
    per = {}
    for name, (rgb, depth) in frames.items():
        m = validate(apply, params, rgb, depth, net)
        per[name] = [m["raw"]["abs_rel"], m["median_scaled"]["abs_rel"]]
    return {"abs_rel": float(np.mean([v[0] for v in per.values()])),
            "abs_rel_median": float(np.mean([v[1] for v in per.values()])), "sequences": per}


def final_metrics(model: DepthModel, source, cfg: PretrainConfig, evaluate_test: bool) -> dict:
    """Per-sequence metrics on `val` (and `test`) at each sequence's native resolution."""
    c = cfg.net
    metrics: dict = {"resolution": "native (sequence default)", "val": {}, "test": {}}
    for split in ("val", "test") if evaluate_test else ("val",):
        stride = cfg.val_stride if split == "val" else cfg.test_stride
        for seq_name in source.list_sequences(split):
            seq = source.load_sequence(split, seq_name)
            metrics[split][seq_name] = evaluate_sequence(model, seq, stride, c.min_depth,
                                                         c.max_depth)
    return metrics


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"],
                             cwd=Path(__file__).parent, capture_output=True, text=True,
                             timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _default_source(cfg: PretrainConfig):
    if cfg.train_data == "randomized":
        from gr_jax.data.synthetic.randomize import RandomizedSource
        return RandomizedSource(cfg.train_sequences, cfg.train_frames, cfg.train_first)
    if cfg.train_data == "mixed":
        from gr_jax.data.synthetic.randomize import MixedSource
        return MixedSource(cfg.train_sequences, cfg.train_frames, cfg.mixed_split_frames,
                           cfg.train_first)
    from gr_jax.data import synthetic
    return synthetic


def _init_params(cfg: PretrainConfig, params):
    """cfg.init_from's weights, checked against the run's network (shapes and config).

    A base network with more blocks per stage (same widths and everything else) is a grown
    start: the start model's parameters are copied by name and every new block's last
    GroupNorm scale is zeroed, so the block returns its (ReLU-ed, hence unchanged) input and
    the grown network computes the start model's function."""
    from gr_jax.models.depth_model import DepthModel
    start = DepthModel.load(cfg.init_from)
    have = start.network.config
    if have != cfg.net:
        if not _grown(have, cfg.net):
            raise ValueError(f"init_from {cfg.init_from}: its network config differs from "
                             "the run's net section (other than more blocks per stage)")
        return _grow_params(start.params, params, cfg.init_from)
    want = jax.tree_util.tree_structure(params)
    if jax.tree_util.tree_structure(start.params) != want or any(
            np.shape(a) != np.shape(b) for a, b in zip(jax.tree.leaves(params),
                                                      jax.tree.leaves(start.params),
                                                      strict=True)):
        raise ValueError(f"init_from {cfg.init_from}: its weights do not fit the network")
    return jax.tree.map(jnp.asarray, start.params)


def _grown(have, want) -> bool:
    """want is have with more blocks in some stages (base networks only)."""
    if not (isinstance(have, BaseNetConfig) and isinstance(want, BaseNetConfig)):
        return False
    if dataclasses.replace(want, stage_blocks=have.stage_blocks) != have:
        return False
    return all(b >= a for a, b in zip(have.stage_blocks, want.stage_blocks, strict=True))


def _grow_params(start, fresh, where: str):
    """fresh's tree with start's leaves copied by path; new blocks' GroupNorm_1 scale = 0."""
    start_flat = {jax.tree_util.keystr(k): v
                  for k, v in jax.tree_util.tree_leaves_with_path(start)}
    used = set()

    def pick(path, leaf):
        key = jax.tree_util.keystr(path)
        if key in start_flat:
            if np.shape(start_flat[key]) != np.shape(leaf):
                raise ValueError(f"init_from {where}: {key} has shape "
                                 f"{np.shape(start_flat[key])}, the run needs {np.shape(leaf)}")
            used.add(key)
            return jnp.asarray(start_flat[key])
        names = [getattr(p, "key", str(p)) for p in path]
        if names[-2:] == ["GroupNorm_1", "scale"]:
            return jnp.zeros_like(leaf)
        return leaf

    out = jax.tree_util.tree_map_with_path(pick, fresh)
    if used != set(start_flat):
        raise ValueError(f"init_from {where}: parameters {sorted(set(start_flat) - used)[:3]} "
                         "have no place in the run's network")
    return out


def train_sequence_names(cfg: PretrainConfig, source) -> list[str]:
    """The train sequences a run uses: the first cfg.train_sequences of the source's (all when
    0; a mixed source's count is its randomised rooms, and every split room is added)."""
    names = list(source.list_sequences("train"))
    if cfg.train_sequences and cfg.train_data != "mixed":
        names = names[:cfg.train_sequences]
    return names


def _write_json(path: Path, obj, indent: int = 2) -> None:
    """obj as JSON at path, written whole to a temporary file and moved over the old one."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=indent) + "\n")
    tmp.replace(path)


def pretrain(out_dir: str | Path, cfg: PretrainConfig | None = None, *, resume: bool = False,
             steps: int | None = None, stop_at: int | None = None,
             overrides: dict | None = None, source=None,
             name: str = SMALL_MODEL, evaluate_test: bool = True,
             progress: bool = True) -> DepthModel | None:
    """Train into out_dir; returns the trained model, also saved as OUT/<name>.{msgpack,json}.

    resume: continue from OUT/state.msgpack with the run's saved config (cfg must be None).
    steps: override cfg.steps (the cosine schedule spans it). stop_at: checkpoint and return
    None after that step. overrides: config keys to change ({"ema_decay": 0.999, "augment":
    {"grayscale": 0.3}}), also of a resumed run, except those that define the state or its data
    (`RESUME_FIXED`); an average added on resume starts at the current weights.
    source: has list_sequences(split), load_sequence(split, name, ...) (default
    gr_jax.data.synthetic).
    """
    out = Path(out_dir)
    state_path, progress_path = out / "state.msgpack", out / "progress.json"
    if resume:
        if cfg is not None:
            raise ValueError("pretrain: resume uses the run's saved config; pass cfg=None")
        if not progress_path.is_file():
            raise FileNotFoundError(f"--resume: {progress_path} not found")
        saved = json.loads(progress_path.read_text())
        cfg = PretrainConfig.from_dict(saved["config"])
        wall_before = float(saved["wall_s"])
    else:
        if state_path.exists():
            raise ValueError(f"--out {out}: holds a run already; pass --resume or pick a new dir")
        cfg = cfg or PretrainConfig()
        wall_before = 0.0
    if steps is not None:
        cfg = dataclasses.replace(cfg, steps=int(steps))
    if overrides:
        cfg = with_overrides(cfg, overrides, resume)
    source = source or _default_source(cfg)
    train_names = train_sequence_names(cfg, source)
    val_names = list(source.list_sequences("val"))
    if not train_names or not val_names:
        raise ValueError("pretrain: the data source has no 'train' or no 'val' sequences")
    if resume and saved["step"] >= cfg.steps:  # finished: evaluate and export again
        network, optimizer, _, _ = training_functions(cfg)
        state = checkpoint.load(state_path, init_state(cfg, network, optimizer))
        params, best_step = export_weights(out, cfg, state, val_names)
        return export_model(out, name, cfg, source, state.replace(params=params), train_names,
                            saved["train_frames"], wall_before, evaluate_test,
                            best_step=best_step)
    h, w = cfg.net.height, cfg.net.width
    rgb, depth = load_frames(source, "train", train_names, h, w, cfg.train_frames)
    val = {n: load_frames(source, "val", [n], h, w, None, cfg.val_stride) for n in val_names}
    if len(rgb) < cfg.batch_size:
        raise ValueError(f"pretrain: {len(rgb)} train frames < batch size {cfg.batch_size}")
    per_epoch = len(rgb) // cfg.batch_size
    out.mkdir(parents=True, exist_ok=True)
    network, optimizer, train_step, apply = training_functions(cfg)
    state = init_state(cfg, network, optimizer)
    if resume:
        state = checkpoint.load(state_path, state)
    elif cfg.init_from:
        params = _init_params(cfg, state.params)
        state = state.replace(params=params, opt_state=optimizer.init(params))

    history = (out / "history.jsonl").open("a")
    use_ema = cfg.ema_decay > 0
    averaged, ema_start = None, int(state.step)
    if use_ema and resume:
        averaged, ema_start = load_average(out, state.params, int(state.step))
    elif use_ema:
        averaged = state.params

    def save_progress(state: TrainState, wall: float) -> None:
        if use_ema:
            checkpoint.save(out / EMA_FILE, {"params": averaged, "step": int(state.step),
                                             "start": ema_start})
        checkpoint.save(state_path, state)
        _write_json(progress_path, {"step": int(state.step), "wall_s": wall,
                                    "config": cfg.to_dict(), "train_frames": len(rgb)})

    judge = _judge(cfg, val_names)
    best = _saved_best(out, int(state.step), judge) if resume else dict(_NO_BEST)
    val_every = cfg.val_every or per_epoch

    t0 = time.perf_counter()
    start = int(state.step)
    bar = tqdm(total=cfg.steps, initial=start, desc="pretrain", disable=not progress,
               mininterval=1.0 if sys.stderr.isatty() else 30.0)
    ema = None
    end = cfg.steps if stop_at is None else min(stop_at, cfg.steps)
    for s in range(start, end):
        idx = batch_indices(len(rgb), cfg.batch_size, s, cfg.seed)
        state, parts = train_step(state, rgb[idx], depth[idx])
        if use_ema:
            averaged = ema_update(averaged, state.params, s - ema_start, cfg.ema_decay)
        loss = float(parts["loss"])
        if not np.isfinite(loss):
            raise ValueError(f"pretrain: loss became {loss} at step {s}")
        ema = loss if ema is None else 0.98 * ema + 0.02 * loss
        bar.update(1)
        bar.set_postfix(loss=f"{ema:.4f}", refresh=False)
        done = s + 1
        if done % val_every == 0 or done == cfg.steps:
            judged = averaged if use_ema else state.params
            m = validate_split(apply, judged, val, cfg.net)
            row = {"step": done, "epoch": done / per_epoch, "loss_ema": ema,
                   "val_abs_rel": m["abs_rel"], "val_abs_rel_median": m["abs_rel_median"],
                   "val_sequences": m["sequences"]}
            if use_ema:
                live = validate_split(apply, state.params, val, cfg.net)
                row.update(live_val_abs_rel=live["abs_rel"],
                           live_val_abs_rel_median=live["abs_rel_median"],
                           live_val_sequences=live["sequences"])
            row["wall_s"] = wall_before + time.perf_counter() - t0
            score = row["val_abs_rel"] + row["val_abs_rel_median"]
            if cfg.select_best and np.isfinite(score) and (best["score"] is None
                                                           or score < best["score"]):
                name_ = f"best_params_{done}.msgpack"
                checkpoint.save(out / name_, judged)
                old_file, best = best["file"], {"step": done, "score": score, "file": name_,
                                                **judge}
                _write_json(out / BEST_INFO, best)
                if old_file and old_file != name_:
                    (out / old_file).unlink(missing_ok=True)
            history.write(json.dumps(row) + "\n")
            history.flush()
            bar.write(f"step {done} epoch {row['epoch']:.1f} loss {ema:.4f} val AbsRel "
                      f"{row['val_abs_rel']:.4f} (median-scaled {row['val_abs_rel_median']:.4f})")
        if done % cfg.checkpoint_every == 0 or done == end:
            save_progress(state, wall_before + time.perf_counter() - t0)
    bar.close()
    history.close()
    wall = wall_before + time.perf_counter() - t0 if start < end else wall_before
    if end < cfg.steps:
        return None
    if cfg.select_best and best["step"] is not None:
        state = state.replace(params=checkpoint.load(out / best["file"], state.params))
    elif use_ema:
        state = state.replace(params=averaged)
    return export_model(out, name, cfg, source, state, train_names, len(rgb), wall,
                        evaluate_test, best_step=best["step"] if cfg.select_best else None)


def _saved_best(out: Path, step: int, judge: dict | None = None,
                legacy_ok: bool = False) -> dict:
    """The best val step so far (select_best) of the run in out, as of checkpoint `step`.

    Its parameters go to a file named by the step, then BEST_INFO points at it, so the two
    agree whenever a run stops; a best from beyond `step` (a step a resume replays) is dropped,
    and so is one scored otherwise than `judge` says (live against averaged weights, another
    val stride, other val sequences). One with no record of some of judge's items (saved
    before they were recorded) is dropped too, unless legacy_ok: training does not compare a
    new score with it, but a finished run's export still takes it. A dropped best's file is
    kept (its step is in its name); it is just no longer the run's best.
    """
    path = out / BEST_INFO
    if path.is_file():
        best = json.loads(path.read_text())
        if best["step"] > step:
            return dict(_NO_BEST)
        if judge and any(best[k] != v if k in best else not legacy_ok
                         for k, v in judge.items()):
            return dict(_NO_BEST)
        return best
    return dict(_NO_BEST)


def _judge(cfg: PretrainConfig, val_names: list[str]) -> dict:
    """What a best val score of a run with cfg on the val sequences val_names means (see
    `_saved_best`)."""
    return {"averaged": cfg.ema_decay > 0, "val_stride": cfg.val_stride,
            "val": list(val_names)}


def export_weights(out: Path, cfg: PretrainConfig, state: TrainState,
                   val_names: list[str]) -> tuple:
    """(params, best step or None) a run exports at its checkpoint `state`: the best val step's
    (select_best, one saved and judged on val_names, or saved before its val sequences were
    recorded), else the moving average (ema_decay; the current weights when none is saved,
    e.g. added on a finished run), else the live weights."""
    step = int(state.step)
    if cfg.select_best:
        best = _saved_best(out, step, _judge(cfg, val_names), legacy_ok=True)
        if best["step"] is not None:
            return checkpoint.load(out / best["file"], state.params), best["step"]
    if cfg.ema_decay > 0:
        return load_average(out, state.params, step)[0], None
    return state.params, None


def load_average(out: Path, params, step: int) -> tuple:
    """(averaged weights, the step the average started at) to go on with at checkpoint `step`:
    OUT/EMA_FILE when it was written with that checkpoint, else the current weights `params`
    from `step` (none saved, or a stale one, e.g. from before the average was switched off or
    ahead of a state a kill left behind). A file of bare weights (written before the file held
    its step) is taken as current, counted from step 0."""
    path = out / EMA_FILE
    if not path.is_file():
        return params, step
    try:
        saved = checkpoint.load(path, {"params": params, "start": 0, "step": 0})
    except ValueError:
        return checkpoint.load(path, params), 0
    if int(saved["step"]) != step:
        return params, step
    return saved["params"], int(saved["start"])


def export_model(out: Path, name: str, cfg: PretrainConfig, source, state: TrainState,
                 train_names: list[str], train_frames: int, wall_s: float,
                 evaluate_test: bool, best_step: int | None = None) -> DepthModel:
    """Evaluate state.params on val (and test); write OUT/<name>.msgpack + manifest."""
    model = DepthModel(FlaxDepthNetwork(cfg.net), state.params)
    metrics = final_metrics(model, source, cfg, evaluate_test)
    model.save(out / name, name=name, training={
        "data": {"split": "train", "source": cfg.train_data, "sequences": train_names,
                 "frames": train_frames,
                 "frames_per_sequence": cfg.train_frames, "seed": cfg.seed},
        "pretrain_config": cfg.to_dict(), "steps": int(state.step),
        **({"selected_step": best_step} if best_step is not None else {}),
        "wall_s": round(wall_s, 1), "git_commit": _git_commit()}, metrics=metrics)
    return model
