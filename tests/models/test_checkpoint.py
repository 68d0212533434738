import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from gr_jax.models import checkpoint
from gr_jax.models.checkpoint import TrainState


def _same(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return (jax.tree.structure(a) == jax.tree.structure(b)
            and all(np.asarray(x).dtype == np.asarray(y).dtype and np.array_equal(x, y)
                    for x, y in zip(la, lb, strict=True)))


def test_params_round_trip_bit_exact(tmp_path, tiny_params):
    params = tiny_params
    path = checkpoint.save(tmp_path / "p.msgpack", params)
    assert _same(checkpoint.load(path, params), params)
    raw = checkpoint.load(path)
    assert _same(raw, jax.tree.map(np.asarray, params))


def test_train_state_round_trip_after_update(tmp_path, tiny_params):
    params = tiny_params
    opt = optax.adamw(1e-3)
    st = opt.init(params)
    g = jax.tree.map(jnp.ones_like, params)
    upd, st = jax.jit(opt.update)(g, st, params)
    state = TrainState(optax.apply_updates(params, upd), st, jnp.asarray(7, jnp.int32),
                       jax.random.PRNGKey(5))
    checkpoint.save(tmp_path / "s.msgpack", state)
    template = TrainState(params, opt.init(params), jnp.asarray(0, jnp.int32),
                          jax.random.PRNGKey(0))
    assert _same(checkpoint.load(tmp_path / "s.msgpack", template), state)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.msgpack"):
        checkpoint.load(tmp_path / "nope.msgpack")
    bad = tmp_path / "bad.msgpack"
    checkpoint.save(bad, {"a": np.zeros(3)})
    with pytest.raises(ValueError, match="bad.msgpack"):
        checkpoint.load(bad, {"b": np.zeros(3)})
