import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from model_helpers import TINY_NET, images

from gr_jax.models.groups import freeze, param_group_labels

X = images(2)
GRAD = jax.jit(jax.grad(lambda p: jnp.mean(jnp.log(TINY_NET.apply(p, X)) ** 2)))


def test_labels_match_structure(tiny_params):
    params = tiny_params
    labels = param_group_labels(params)
    assert jax.tree.structure(labels) == jax.tree.structure(params)
    assert set(jax.tree.leaves(labels["encoder"])) == {"encoder"}
    assert set(jax.tree.leaves(labels["decoder"])) == {"decoder"}
    wrapped = param_group_labels({"params": params})
    assert wrapped["params"] == labels
    with pytest.raises(ValueError, match="top-level"):
        param_group_labels({"backbone": {}})


@pytest.mark.parametrize("frozen,trained", [("decoder", "encoder"), ("encoder", "decoder")])
def test_frozen_group_bit_identical_after_updates(frozen, trained, tiny_params):
    params = tiny_params
    opt = freeze(optax.adamw(1e-2, weight_decay=0.1), params, frozen)

    @jax.jit
    def step(p, state):
        updates, state = opt.update(GRAD(p), state, p)
        return optax.apply_updates(p, updates), state

    p, state = params, opt.init(params)
    for _ in range(2):
        p, state = step(p, state)
    same = lambda a, b: all(np.array_equal(x, y) for x, y in
                            zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))
    assert same(p[frozen], params[frozen])
    changed = [not np.array_equal(x, y) for x, y in
               zip(jax.tree.leaves(p[trained]), jax.tree.leaves(params[trained]), strict=True)]
    assert all(changed)


def test_freeze_rejects_unknown_group(tiny_params):
    with pytest.raises(ValueError, match="head"):
        freeze(optax.adam(1e-3), tiny_params, "head")


def test_freeze_program_does_not_depend_on_hash_seed():
    """Same HLO in every process, so the persistent compilation cache can hit across runs."""
    import os
    import subprocess
    import sys

    code = ("import hashlib, jax, jax.numpy as jnp, optax\n"
            "from gr_jax.models.groups import freeze\n"
            "p = {g: {'w': jnp.ones(2)} for g in ('encoder', 'decoder', 'head')}\n"
            "labels = {g: {'w': g} for g in p}\n"
            "opt = freeze(optax.adam(1e-3), p, ('decoder',), labels)\n"
            "hlo = jax.jit(opt.update).lower(p, opt.init(p), p).as_text()\n"
            "print(hashlib.sha1(hlo.encode()).hexdigest())\n")
    out = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, "PYTHONHASHSEED": seed}).stdout
           for seed in ("1", "2", "3")]
    assert out[0] and out[0] == out[1] == out[2]
