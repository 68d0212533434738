import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from conftest import TINY_NET, images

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
