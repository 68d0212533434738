"""Block hash table on device: block coordinate -> pool slot, looked up and filled in jitted code.

Open addressing with linear probing over a power-of-two table of slot ids (-1 = empty). A key
lives within `PROBES` positions of its hash, so a lookup reads all of them at once (no loop).
Insertion places every pending key in rounds: each round, keys whose probe position is empty
bid for it with a scatter-min of their index; the winner takes the position, the rest move on
one probe. There are no deletions: eviction rebuilds the table from the slots still in use.
Keys that find no place within `PROBES` positions (a table far above half full) are reported.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax

PROBES = 16
_PRIMES = (73856093, 19349663, 83492791)  # Teschner et al. 2003, spatial hashing
_INT_MAX = jnp.iinfo(jnp.int32).max


def hash_coords(coords: jax.Array, size: int) -> jax.Array:
    """[...] int32 table position of block coordinates [..., 3] int32 (size a power of two)."""
    c = coords.astype(jnp.uint32)
    h = (c[..., 0] * jnp.uint32(_PRIMES[0])) ^ (c[..., 1] * jnp.uint32(_PRIMES[1])) \
        ^ (c[..., 2] * jnp.uint32(_PRIMES[2]))
    # MurmurHash3's finaliser: the XOR of products alone leaves runs of neighbouring blocks in
    # neighbouring positions, and linear probing turns runs into long clusters.
    h = (h ^ (h >> 16)) * jnp.uint32(0x85EBCA6B)
    h = (h ^ (h >> 13)) * jnp.uint32(0xC2B2AE35)
    h = h ^ (h >> 16)
    return (h & jnp.uint32(size - 1)).astype(jnp.int32)


def lookup(table: jax.Array, block_coords: jax.Array, coords: jax.Array,
           valid: jax.Array) -> jax.Array:
    """Slots [N] int32 of coords [N, 3] (-1 = absent or not valid [N])."""
    size = table.shape[0]
    pos = (hash_coords(coords, size)[:, None] + jnp.arange(PROBES)) & (size - 1)
    slot = table[pos]
    held = block_coords[jnp.maximum(slot, 0)]
    match = (slot >= 0) & jnp.all(held == coords[:, None, :], -1) & valid[:, None]
    return jnp.max(jnp.where(match, slot, -1), axis=1)


def insert(table: jax.Array, coords: jax.Array, slots: jax.Array,
           pending: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(table, placed [N] bool) after inserting coords [N, 3] -> slots [N] where pending [N].

    The pending keys must be distinct and absent from the table. Rounds run while keys are
    left (usually one or two of the PROBES).
    """
    size = table.shape[0]
    n = coords.shape[0]
    base = hash_coords(coords, size)
    ids = jnp.arange(n, dtype=jnp.int32)

    def round_(state):
        r, table, placed = state
        pos = (base + r) & (size - 1)
        bid = pending & ~placed & (table[pos] < 0)
        won = jnp.full(size, _INT_MAX, jnp.int32).at[jnp.where(bid, pos, size)].min(
            ids, mode="drop")
        win = bid & (won[pos] == ids)
        table = table.at[jnp.where(win, pos, size)].set(slots, mode="drop")
        return r + 1, table, placed | win

    def left(state):
        r, _, placed = state
        return (r < PROBES) & jnp.any(pending & ~placed)

    _, table, placed = lax.while_loop(left, round_, (0, table, jnp.zeros(n, bool)))
    return table, placed


@functools.partial(jax.jit, static_argnums=2)  # eager, its while_loop compiled on every call
def build(block_coords: jax.Array, used: jax.Array, size: int) -> tuple[jax.Array, jax.Array]:
    """(table [size], placed [C]) holding every used slot of block_coords [C, 3]."""
    table = jnp.full(size, -1, jnp.int32)
    slots = jnp.arange(block_coords.shape[0], dtype=jnp.int32)
    return insert(table, block_coords, slots, used)
