"""Marching cubes per block: a jitted kernel classifies cubes and lattice edges, the host
assembles each block's mesh with one vertex per crossing edge.

Block b owns the cubes whose lowest corner is one of its voxels; they read the first voxel
layer of b's upper neighbours, so the kernel reads a (B+1)^3 window per block (neighbours
found in the device hash table) as bit words along z (inside, observed). A cube is meshed only
if all eight corners were observed (weight > 0) and some, not all, are inside. The kernel
returns the cubes' configurations, which cubes are meshed, and which lattice edges of the
window (start g in [0, B]^3, axis a, g_a < B) cross the zero level and are used by a meshed
cube of the block, as bit words. The host computes each needed edge's vertex once (t = f0 /
(f0 - f1) in float64 from the edge's two float32 voxels, measured from its lower end, so the
same edge seen from two blocks gives bitwise the same vertex) and emits triangles as indices
into those vertices. Edges off the block's faces are the block's alone; those on a face are
shared with neighbours: they carry a key (global voxel, axis) and are welded by it.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.mapping import hashing
from gr_jax.mapping.mc_tables import CORNERS, EDGE_AXIS, EDGES, triangle_table
from gr_jax.mapping.volume import CHANNELS, TSDFVolume

_KEY_BITS = 20  # per axis, for edge keys: voxel indices within +-2^19
CHUNK = 1024  # blocks per kernel call: a few compiled shapes, bounded device scratch
MAX_BLOCK = 30  # a window row's S = B + 1 bits in an int32 word


@dataclasses.dataclass(frozen=True)
class BlockMesh:
    """Meshes of a set of blocks, vertices welded within the set.

    pos [V, 3] float64 vertex positions in voxel units (global voxel index + t on the axis);
    colour [V, 3] float64; key [V] int64 lattice-edge key of vertices on a block face (-1 =
    inside one block, never shared); faces [F, 3] int64 indices into the vertices, wound so
    normals point to TSDF > 0; face_block [F] index of the face's block in the set.
    """

    pos: np.ndarray
    colour: np.ndarray
    key: np.ndarray
    faces: np.ndarray
    face_block: np.ndarray

    @staticmethod
    def empty() -> BlockMesh:
        z = np.zeros
        return BlockMesh(z((0, 3)), z((0, 3)), z(0, np.int64), z((0, 3), np.int64),
                         z(0, np.int64))


def edge_key(start: np.ndarray, axis) -> np.ndarray:
    """int64 key of the lattice edge from voxel start [..., 3] (biased >= 0) along axis.

    Linear in the voxel index while no field overflows: key(s + d) = key(s) + key(d, 0) + ...
    """
    s = start.astype(np.int64)
    return (((s[..., 0] << _KEY_BITS | s[..., 1]) << _KEY_BITS | s[..., 2]) << 2) | axis


@functools.lru_cache(maxsize=4)
def _tables(B: int) -> dict[str, np.ndarray]:
    """Static index tables over a block's window edges r = axis * S^3 + linear(g), S = B + 1.

    g [E, 3] (float64), axis [E]; w0/w1 [E] window index of the edge's two ends; shared [E]
    on a block face; lkey [E] key offset; nb/vox [S^3]: the window point's neighbour (0..7)
    and voxel in it; tri [sum(count), 3] edge offsets of the triangles of every configuration
    in turn (config c's count[c] rows from tri_start[c]): for a cube at window index w, edge
    r = w + tri.
    """
    S = B + 1
    g = np.stack(np.meshgrid(*[np.arange(S)] * 3, indexing="ij"), -1).reshape(-1, 3)
    stride = np.array([S * S, S, 1])
    axis = np.repeat(np.arange(3), S**3)
    gg = np.tile(g, (3, 1))
    w0 = np.tile(g @ stride, 3)
    off_axis = np.ones((len(gg), 3), bool)
    off_axis[np.arange(len(gg)), axis] = False
    shared = np.any(off_axis & ((gg == 0) | (gg == B)), 1)
    table, count = triangle_table()
    start = CORNERS[EDGES[:, 0]] @ stride + EDGE_AXIS * S**3  # edge e of the cube at c: c + .
    tri = np.concatenate([start[table[c, :count[c]]] for c in range(256)]).astype(np.int32)
    return dict(g=gg.astype(np.float64), axis=axis, w0=w0, w1=w0 + stride[axis], shared=shared,
                lkey=edge_key(gg, axis), nb=(g // B) @ np.array([1, 2, 4]),
                vox=((g % B) @ np.array([B * B, B, 1])), tri=tri, count=count,
                tri_start=np.cumsum(count) - count,
                cube=(np.stack(np.meshgrid(*[np.arange(B)] * 3, indexing="ij"), -1)
                      .reshape(-1, 3) @ stride))


def _pack(x: jax.Array) -> jax.Array:
    """int32 words of bool x [..., n] along its last axis (bit k = x[..., k])."""
    return jnp.sum(x.astype(jnp.int32) << jnp.arange(x.shape[-1], dtype=jnp.int32), -1)


@functools.partial(jax.jit, static_argnames=("block_size",))
def _classify(voxels, table, block_coords, coords, valid, *, block_size: int):
    """Cube configurations and bit words per block (bit z along the window's last axis):

    config [N, B^3] uint8 (bit i: corner i inside, TSDF < 0); meshed [N, B, B] words (all eight
    corners observed, some inside, some not); need [N, 3, S, S] words: the window edge along
    axis a crosses the zero level and a meshed cube of the block uses it (words of edges that
    leave the window are 0); nslot [N, 8] pool slots of the block and its seven upper
    neighbours (-1 = none). Words keep the kernel's work and output ~B times smaller.
    """
    B = block_size
    N = coords.shape[0]
    nbc = coords[:, None, :] + jnp.asarray(CORNERS, jnp.int32)
    nslot = hashing.lookup(table, block_coords, nbc.reshape(-1, 3),
                           jnp.repeat(valid, 8)).reshape(N, 8)
    v5 = voxels.reshape(voxels.shape[0], CHANNELS, B, B, B)
    a = slice(0, B)

    def read(nb: int, sel) -> tuple[jax.Array, jax.Array]:
        """(inside, observed) of neighbour nb's voxels at sel, as words along z."""
        s = nslot[:, nb]
        x = v5[(jnp.maximum(s, 0), slice(0, 2)) + sel]
        seen = (x[:, 1] > 0) & (s >= 0).reshape((N,) + (1,) * (x.ndim - 2))
        return _pack(x[:, 0] < 0), _pack(seen)

    def words(nb_lo: int, nb_hi: int, sel) -> tuple[jax.Array, jax.Array]:
        """Words of z in [0, B) from neighbour nb_lo plus bit B from nb_hi's z = 0 layer."""
        i0, s0 = read(nb_lo, sel + (a,))
        x = v5[(jnp.maximum(nslot[:, nb_hi], 0), slice(0, 2)) + sel + (0,)]
        ok = (nslot[:, nb_hi] >= 0).reshape((N,) + (1,) * (x.ndim - 2))
        return (i0 | ((x[:, 0] < 0).astype(jnp.int32) << B),
                s0 | (((x[:, 1] > 0) & ok).astype(jnp.int32) << B))

    cat = jnp.concatenate
    own, yrow, xrow, corner = (words(0, 4, (a, a)), words(2, 6, (a, 0)), words(1, 5, (0, a)),
                               words(3, 7, (0, 0)))
    inside, seen = (cat([cat([own[k], yrow[k][:, :, None]], 2),
                         cat([xrow[k], corner[k][:, None]], 1)[:, None]], 1) for k in range(2))
    # Cubes (x, y, z): their four (x, y) columns' words, and bit z with bit z + 1.
    col = lambda w: (w[:, :B, :B], w[:, 1:, :B], w[:, :B, 1:], w[:, 1:, 1:])  # noqa: E731
    i00, i10, i01, i11 = col(inside)
    s00, s10, s01, s11 = col(seen)
    all_in = i00 & i10 & i01 & i11
    any_in = i00 | i10 | i01 | i11
    all_seen = s00 & s10 & s01 & s11
    meshed = all_seen & (all_seen >> 1) & (any_in | (any_in >> 1)) & ~(all_in & (all_in >> 1))
    meshed = meshed & ((1 << B) - 1)
    # Configurations of the B^3 cubes (bit i: corner i = (dx, dy, dz) inside).
    z = jnp.arange(B, dtype=jnp.int32)
    config = jnp.zeros((N, B, B, B), jnp.int32)
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        w = inside[:, dx:dx + B, dy:dy + B, None] >> z
        config = config | ((w & 1) << (dx + 2 * dy)) | ((w >> 1 & 1) << (dx + 2 * dy + 4))
    # Edge (g, a) is used by the cubes g - d, d in {0, 1} on the two other axes.
    mp = jnp.pad(meshed, ((0, 0), (1, 1), (1, 1)))
    m_y = mp[:, 1:-1, 1:] | mp[:, 1:-1, :-1]  # [N, B, S]: x-edges, cubes at y, y - 1
    m_x = mp[:, 1:, 1:-1] | mp[:, :-1, 1:-1]  # [N, S, B]: y-edges, cubes at x, x - 1
    m_xy = mp[:, 1:, 1:] | mp[:, :-1, 1:] | mp[:, 1:, :-1] | mp[:, :-1, :-1]  # [N, S, S]
    need_x = (inside[:, :B] ^ inside[:, 1:]) & (m_y | (m_y << 1))
    need_y = (inside[:, :, :B] ^ inside[:, :, 1:]) & (m_x | (m_x << 1))
    need_z = (inside ^ (inside >> 1)) & m_xy
    need = jnp.stack([jnp.pad(need_x, ((0, 0), (0, 1), (0, 0))),
                      jnp.pad(need_y, ((0, 0), (0, 0), (0, 1))), need_z], 1)
    return (config.astype(jnp.uint8).reshape(N, -1), meshed.astype(_word(B)),
            need.astype(_word(B + 1)), nslot)


def _word(bits: int):
    """The smallest unsigned dtype holding `bits` bits (host arrays stay small)."""
    return jnp.uint8 if bits <= 8 else jnp.uint16 if bits <= 16 else jnp.uint32


def _bucket(n: int) -> int:
    """Kernel batch size >= n: powers of two from 64 up to CHUNK (few compiled shapes)."""
    return min(CHUNK, max(64, 1 << int(np.ceil(np.log2(max(n, 1))))))


def classify(volume: TSDFVolume, slots: np.ndarray):
    """Yields (first block, `_classify`'s outputs on host) per chunk of the blocks at pool
    slots [M]. Every chunk is dispatched first: the host works on one while the next runs."""
    M = len(slots)
    coords = np.asarray(volume.block_coords)[slots]
    N = _bucket(M)
    outs = []
    for lo in range(0, M, N):
        c = np.zeros((N, 3), np.int32)
        n = min(N, M - lo)
        c[:n] = coords[lo:lo + n]
        outs.append((lo, n, _classify(volume.voxels, volume.table, volume.block_coords,
                                      jnp.asarray(c), jnp.asarray(np.arange(N) < n),
                                      block_size=volume.block_size)))
    for lo, n, out in outs:
        yield lo, tuple(np.asarray(x)[:n] for x in out)


@functools.lru_cache(maxsize=4)
def _bit_table(width: int) -> tuple[np.ndarray, np.ndarray]:
    """(count [2^width], bits [2^width, width]): set bits of every word, lowest first."""
    w = np.arange(1 << width)[:, None]
    on = (w >> np.arange(width)) & 1
    return on.sum(1), np.argsort(1 - on, axis=1, kind="stable")


def _set_bits(words: np.ndarray, width: int) -> np.ndarray:
    """Sorted flat indices word * width + bit of the set bits of words (< 2^width)."""
    w = words.reshape(-1)
    nz = np.flatnonzero(w)
    if width > 12:  # no table: unpack (little-endian bytes: bit k of the word is column k)
        bits = np.unpackbits(w[nz].view(np.uint8).reshape(len(nz), -1), axis=1,
                             bitorder="little")
        row, bit = np.nonzero(bits)
        return nz[row] * width + bit
    count, bits = _bit_table(width)
    val = w[nz]
    n = count[val]
    end = np.cumsum(n)
    # Row val of the bit table, entry k, for the k-th set bit of each word.
    total = int(end[-1]) if len(n) else 0
    at = np.repeat(val.astype(np.int64) * width - (end - n), n) + np.arange(total)
    return np.repeat(nz * width, n) + bits.reshape(-1)[at]


def groups(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rep [G], inv [K]): one index per distinct key of keys [K] and each key's group, so that
    keys[rep[inv]] == keys. An unstable sort: which copy represents a group is unspecified."""
    order = np.argsort(keys)
    sk = keys[order]
    new = np.empty(len(keys), bool)
    new[:1] = True
    np.not_equal(sk[1:], sk[:-1], out=new[1:])
    inv = np.empty(len(keys), np.int64)
    inv[order] = np.cumsum(new) - 1
    return order[new], inv


def mesh_blocks(volume: TSDFVolume, slots: np.ndarray) -> BlockMesh:
    """Meshes of the blocks at pool slots [M], vertices welded within the set."""
    slots = np.asarray(slots, np.int64)
    if len(slots) == 0:
        return BlockMesh.empty()
    B = volume.block_size
    if B > MAX_BLOCK:
        raise ValueError(f"block_size: extraction supports up to {MAX_BLOCK}, got {B}")
    S = B + 1
    tb = _tables(B)
    E, V = 3 * S**3, B**3
    eid, cid, conf, nslot = [], [], [], []
    for lo, (config, meshed, need, ns) in classify(volume, slots):
        eid.append(_set_bits(need, S) + lo * E)
        c = _set_bits(meshed, B)
        conf.append(config.reshape(-1)[c])
        cid.append(c + lo * V)
        nslot.append(ns)
    eid, cid, conf, nslot = map(np.concatenate, (eid, cid, conf, nslot))
    coords = np.asarray(volume.block_coords)[slots].astype(np.int64)
    # Needed edges (block, window edge); shared ones welded by key, one copy kept (copies are
    # bitwise equal: the same two voxels).
    blk, r = np.divmod(eid, E)
    bkey = edge_key(coords * B + (1 << (_KEY_BITS - 1)), 0)
    sh = np.flatnonzero(tb["shared"][r])
    keys = bkey[blk[sh]] + tb["lkey"][r[sh]]
    first, inv = groups(keys)
    keep = ~tb["shared"][r]
    keep[sh[first]] = True
    vid = np.cumsum(keep) - 1
    vid[sh] = vid[sh[first]][inv]
    # Vertices of the kept edges: interpolate the pool's voxels at the edge's two ends.
    kb, kr = blk[keep], r[keep]
    pool = np.asarray(volume.voxels).reshape(-1)
    base = nslot.astype(np.int64).reshape(-1) * (CHANNELS * V)
    w0, w1 = tb["w0"][kr], tb["w1"][kr]
    at0 = base[kb * 8 + tb["nb"][w0]] + tb["vox"][w0]
    at1 = base[kb * 8 + tb["nb"][w1]] + tb["vox"][w1]
    f0, f1 = pool[at0].astype(np.float64), pool[at1].astype(np.float64)
    den = f0 - f1
    t = np.clip(np.where(den != 0, f0 / np.where(den != 0, den, 1.0), 0.0), 0.0, 1.0)
    # Rows gathered with np.take: several times faster than fancy indexing of 2-d arrays.
    pos = np.take((coords * B).astype(np.float64), kb, 0) + np.take(tb["g"], kr, 0)  # exact
    pos.reshape(-1)[3 * np.arange(len(kr)) + tb["axis"][kr]] += t
    rgb = np.arange(2, 5) * V
    c0, c1 = pool[at0[:, None] + rgb], pool[at1[:, None] + rgb]
    colour = c0 + t[:, None] * (c1 - c0)  # the difference in float32, as the soup had it
    key = np.full(len(kr), -1, np.int64)
    ks = tb["shared"][kr]
    key[ks] = bkey[kb[ks]] + tb["lkey"][kr[ks]]
    # Triangles of the meshed cubes, as indices into the vertices; a group of blocks at a
    # time, as its cubes use only its edges (a small map from edge to vertex).
    n = tb["count"][conf]
    cblk = cid // V
    cut_e = np.searchsorted(blk, np.arange(0, len(slots) + CHUNK, CHUNK))
    cut_c = np.searchsorted(cblk, np.arange(0, len(slots) + CHUNK, CHUNK))
    vmap = np.empty(CHUNK * E, np.int32)  # read only at needed edges, all set
    faces = []
    for g in range(len(cut_e) - 1):
        e, c = slice(cut_e[g], cut_e[g + 1]), slice(cut_c[g], cut_c[g + 1])
        if c.stop == c.start:
            continue
        vmap[eid[e] - g * CHUNK * E] = vid[e]
        ng, cg = n[c], conf[c]
        row = np.arange(ng.sum()) + np.repeat(tb["tri_start"][cg] - (np.cumsum(ng) - ng), ng)
        at = (cid[c] - g * CHUNK * V) // V * E + tb["cube"][cid[c] % V]
        faces.append(vmap[np.take(tb["tri"], row, 0) + np.repeat(at.astype(np.int32), ng)[:, None]])
    faces = np.concatenate(faces).astype(np.int64) if faces else np.zeros((0, 3), np.int64)
    return BlockMesh(pos, colour, key, faces, np.repeat(cblk, n))
