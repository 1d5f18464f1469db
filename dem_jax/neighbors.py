"""Cell-list neighbour search into fixed-capacity slot arrays, O(N).

Build (jittable, fixed shapes):
  1. cell id of each active particle on a grid of ``cell_size`` (>= 2 r_max + skin), in 2-D or
     3-D (the domain's dimension), wrapping along periodic axes; inactive rows go to a sentinel cell past the grid;
  2. one sort by cell id (ties by index); each cell's particles are a contiguous run
     [start, start + count) of the sorted order;
  3. a loop over lanes 0 .. (densest cell's count) - 1 reads, for every particle, the lane-th
     particle of each of its 3 x 3 (3-D: 3 x 3 x 3) neighbouring cells, keeps it when
     |x_j - x_i| < r_i + r_j + skin and writes it into the particle's next free slot. The loop
     runs over (N,) vectors, so no (N, candidates) array is formed, and its trip count is set
     by the positions at this build: there is no cell capacity to set.
A particle with more partners than the K slots sets an overflow bit (never a silent drop) and
the value needed is recorded. Walls (segments in 2-D, planes in 3-D) are searched by brute force over particles x
walls at each rebuild; the pairs within reach go into one global list of
``max_wall_contacts`` slots, so the per-step wall work scales with the particles near walls,
not with N.

After a rebuild the history (the tangential spring) of every pair that persists is carried
over from its old slot (matched by partner id); new pairs start at zero.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from .errors import Diagnostics, ErrorCode
from .particles import Particles
from .space import fold
from .state import Contacts, SimConfig
from .walls.planes import Planes
from .walls.planes import closest_point as closest_on_planes
from .walls.segments import closest_point


def stencil(dim: int) -> tuple:
    """Offsets of the 3^dim neighbouring cells (x slowest), as tuples of dim ints."""
    return tuple(itertools.product((-1, 0, 1), repeat=dim))


STENCIL = stencil(2)  # the 3 x 3 neighbouring cells of the 2-D grid


def cell_coords(pos, config: SimConfig):
    """Integer cell coordinates (one (N,) int32 array per dimension) of positions (N, D)."""
    shape = config.grid_shape
    lo = jnp.asarray(config.domain_lo, pos.dtype)
    c = jnp.floor((pos - lo) / jnp.asarray(config.cell_widths, pos.dtype)).astype(jnp.int32)
    return tuple(jnp.mod(c[:, d], n) if periodic else jnp.clip(c[:, d], 0, n - 1)
                 for d, (n, periodic) in enumerate(zip(shape, config.periodic)))


def cell_runs(pos, active, config: SimConfig):
    """Particles sorted by cell, and where each particle's neighbouring cells lie in that order.

    Returns (order (N,) int32: particle indices sorted by cell id, ties by index;
    begin, end (N, 3^D) int32: the run [begin, end) of ``order`` in each cell of the particle's
    stencil (empty outside a wall-bounded grid); the largest cell count () int32).
    """
    n = pos.shape[0]
    shape = config.grid_shape
    n_cells = int(np.prod(shape))
    coords = cell_coords(pos, config)
    strides = np.cumprod((1,) + tuple(shape[:-1]))  # cell id = cx + nx cy (+ nx ny cz)
    cid = jnp.where(active, sum(int(st) * c for st, c in zip(strides, coords)), n_cells)
    ids = jnp.arange(n, dtype=jnp.int32)
    if (n_cells + 1) * n < 2**31:  # one int32 key per particle sorts fastest
        key = jnp.sort(cid * n + ids)
        sorted_cid, order = key // n, key % n
    else:
        sorted_cid, order = jax.lax.sort((cid, ids), num_keys=1, is_stable=True)
    count = jax.ops.segment_sum(jnp.ones_like(cid), cid, n_cells + 1)
    # each cell's first place in the sorted order (N for an empty cell, whose run is empty); a
    # scatter, which XLA computes once, where a prefix sum of the counts would be fused into
    # every one of the N 3^D reads below
    start = jnp.full((n_cells + 1,), n, jnp.int32).at[sorted_cid].min(ids)
    off = jnp.asarray(stencil(len(shape)), jnp.int32)
    near = [c[:, None] + off[:, d] for d, c in enumerate(coords)]  # (N, 3^D) each
    ok = jnp.ones(near[0].shape, bool)
    for d, c in enumerate(near):
        if config.periodic[d]:
            near[d] = jnp.mod(c, shape[d])
        else:
            ok = ok & (c >= 0) & (c < shape[d])
    cell = jnp.where(ok, sum(int(st) * c for st, c in zip(strides, near)), 0)
    # the cells computed once (divided by an exact 1 known only at run time), not in each of
    # the two gathers that read them (see dem_jax.forces.computed_once)
    cell = jax.lax.div(cell, jnp.where(cell >= 0, 1, -1).astype(cell.dtype))
    begin = start[cell]
    end = begin + jnp.where(ok, count[cell], 0)
    return order, begin, end, jnp.max(count[:n_cells])


def build_neighbors(particles: Particles, config: SimConfig):
    """Neighbour slots (N, K) int32 of every particle (padding N) and the most partners any
    particle has (which may exceed K: an overflow the caller flags)."""
    pos, r, active = particles.pos, particles.radius, particles.active
    n, k = pos.shape[0], config.max_neighbors
    order, begin, end, densest = cell_runs(pos, active, config)
    rows = jnp.arange(n, dtype=jnp.int32)
    slots = jnp.arange(k, dtype=jnp.int32)
    cols = [pos[:, d] for d in range(pos.shape[1])]
    reach0 = r + config.skin

    def lane(lane_no, carry):  # the lane_no-th particle of each cell of the stencil
        idx, total = carry
        for b in range(begin.shape[1]):
            at = begin[:, b] + lane_no
            j = order[jnp.minimum(at, n - 1)]
            d2 = sum(fold(x[j] - x, axis, config) ** 2 for axis, x in enumerate(cols))
            reach = reach0 + r[j]
            keep = (at < end[:, b]) & (j != rows) & active & (d2 < reach * reach)
            # the next free slot; a select over the K slots is cheaper than a scatter on XLA:CPU
            idx = jnp.where(keep[:, None] & (slots == total[:, None]), j[:, None], idx)
            total = total + keep
        return idx, total

    idx, total = jax.lax.fori_loop(0, densest, lane, (jnp.full((n, k), n, jnp.int32), jnp.zeros((n,), jnp.int32)))
    return idx, jnp.max(total)


def build_wall_list(particles: Particles, walls, config: SimConfig):
    """The (particle, wall) pairs closer than r + skin (segments in 2-D, :class:`Planes` in 3-D),
    packed into one global list.

    Returns (pid (Mw,), sid (Mw,)) int32 with Mw = ``config.max_wall_contacts`` (empty slots
    hold N and S) and the number of pairs found. The list is in ascending order of the key
    pid * S + sid, which makes history matching a binary search.
    """
    n, s = particles.n, walls.n
    mw = config.max_wall_contacts
    if s == 0:
        return jnp.full((mw,), n, jnp.int32), jnp.full((mw,), 0, jnp.int32), jnp.zeros((), jnp.int32)
    reach = particles.radius[:, None] + config.skin
    if isinstance(walls, Planes):
        height = closest_on_planes(particles.pos[:, None, :], walls.point[None], walls.normal[None], walls.bounded[None],
                               walls.edges[None])[2]
        near = height < reach  # a centre behind a plane counts too: it must push back
    else:
        px, py = particles.pos[:, 0:1], particles.pos[:, 1:2]
        qx, qy, _ = closest_point(
            px, py, walls.a[None, :, 0], walls.a[None, :, 1], walls.b[None, :, 0], walls.b[None, :, 1], walls.bulge[None]
        )
        dx, dy = qx - px, qy - py
        near = dx * dx + dy * dy < reach * reach
    near = (particles.active[:, None] & near).reshape(-1)
    rank = jnp.cumsum(near, dtype=jnp.int32)
    slot = jnp.where(near & (rank <= mw), rank - 1, mw)
    flat = jnp.arange(n * s, dtype=jnp.int32)
    pid = jnp.full((mw + 1,), n, jnp.int32).at[slot].set(flat // s, mode="drop")[:mw]
    sid = jnp.full((mw + 1,), s, jnp.int32).at[slot].set(flat % s, mode="drop")[:mw]
    return pid, sid, rank[-1]


def carry_wall_history(pid, sid, old_pid, old_sid, old_xi, n_walls: int):
    """Tangential spring of each new wall pair, from the old list (matched by key)."""
    width = n_walls + 1
    new_key = pid * width + sid
    old_key = old_pid * width + old_sid  # ascending (empty slots last, largest key)
    at = jnp.clip(jnp.searchsorted(old_key, new_key), 0, old_key.shape[0] - 1)
    hit = (old_key[at] == new_key) & (sid < n_walls)
    return jnp.where(hit.reshape(hit.shape + (1,) * (old_xi.ndim - 1)), old_xi[at], 0.0)


def carry_history(new_idx, old_idx, old_xi, fill: int):
    """History (N, K, *H) of each new slot, taken from the old slot with the same partner
    (zero for new pairs)."""
    match = (new_idx[:, :, None] == old_idx[:, None, :]) & (new_idx[:, :, None] != fill)
    extra = (1,) * (old_xi.ndim - 2)
    return jnp.sum(jnp.where(match.reshape(match.shape + extra), old_xi[:, None], 0.0), axis=2)


def _upper_rank(idx):
    """For the (N, K) slots ``idx`` flattened: (is the slot's partner j > its row i, the running
    count of such slots, (N K,) int32 each)."""
    n, k = idx.shape
    rows = jnp.repeat(jnp.arange(n, dtype=jnp.int32), k)
    cols = idx.reshape(-1)
    upper = (cols < n) & (cols > rows)
    return upper, jnp.cumsum(upper, dtype=jnp.int32)


def build_pairs(idx, capacity: int):
    """The pairs i < j of the (N, K) slots ``idx`` (each pair sits in both rows), once each, in
    row order, packed into ``capacity`` entries.

    Returns (pair_i, pair_j (P,) int32, N for an empty entry; slot (P,) int32, the flat index
    into the (N, K) slots each pair came from, N K for an empty entry; the number of pairs).
    """
    n, k = idx.shape
    upper, rank = _upper_rank(idx)
    at = jnp.where(upper & (rank <= capacity), rank - 1, capacity)
    slot = jnp.full((capacity + 1,), n * k, jnp.int32).at[at].set(jnp.arange(n * k, dtype=jnp.int32), mode="drop")
    slot = slot[:capacity]
    filled = slot < n * k
    pair_j = idx.reshape(-1)[jnp.minimum(slot, n * k - 1)]
    return jnp.where(filled, slot // k, n), jnp.where(filled, pair_j, n), slot, rank[-1]


def carry_pair_history(idx, slot, old_idx, old_xi):
    """History (P, *H) of each new pair (its upper slot ``slot`` in the new slots ``idx``),
    taken from the old pair list (the packing of the old slots ``old_idx``, histories
    ``old_xi``); zero for new pairs."""
    n, k = idx.shape
    p = old_xi.shape[0]
    upper, rank = _upper_rank(old_idx)
    padded = jnp.concatenate([old_xi, jnp.zeros((1,) + old_xi.shape[1:], old_xi.dtype)])
    per_slot = padded[jnp.where(upper & (rank <= p), rank - 1, p)].reshape(old_idx.shape + old_xi.shape[1:])
    carried = carry_history(idx, old_idx, per_slot, n).reshape((n * k,) + old_xi.shape[1:])
    return jnp.where((slot < n * k).reshape(slot.shape + (1,) * (old_xi.ndim - 1)), carried[jnp.minimum(slot, n * k - 1)],
                     0.0)


def rebuild(particles: Particles, walls, contacts: Contacts, config: SimConfig, bodies=None):
    """New contact slots for the current positions, history carried over; the body poses of
    the build are recorded for the skin check of moving walls. In 3-D the slots are packed
    into the pair list (each pair once), which holds the histories.

    Returns (Contacts, Diagnostics of this build).
    """
    n, s = particles.n, walls.n
    idx, need_k = build_neighbors(particles, config)
    pid, sid, need_kw = build_wall_list(particles, walls, config)
    pairs = dict(pair_i=contacts.pair_i, pair_j=contacts.pair_j, pair_xi=contacts.pair_xi)
    need_p = jnp.zeros((), jnp.int32)
    capacity = config.pair_capacity(n)
    if capacity:
        pair_i, pair_j, slot, need_p = build_pairs(idx, capacity)
        pairs = dict(pair_i=pair_i, pair_j=pair_j,
                     pair_xi=carry_pair_history(idx, slot, contacts.nbr_idx, contacts.pair_xi))
        nbr_xi = contacts.nbr_xi
    else:
        nbr_xi = carry_history(idx, contacts.nbr_idx, contacts.nbr_xi, n)
    flags = (
        jnp.where(need_k > config.max_neighbors, ErrorCode.NEIGHBOR_OVERFLOW, 0)
        | jnp.where(need_kw > config.max_wall_contacts, ErrorCode.WALL_OVERFLOW, 0)
        | jnp.where(need_p > capacity, ErrorCode.PAIR_OVERFLOW, 0)
    ).astype(jnp.int32)
    new = Contacts(
        nbr_idx=idx,
        nbr_xi=nbr_xi,
        **pairs,
        wall_pid=pid,
        wall_sid=sid,
        wall_xi=carry_wall_history(pid, sid, contacts.wall_pid, contacts.wall_sid, contacts.wall_xi, s),
        ref_pos=particles.pos,
        body_ref=contacts.body_ref if bodies is None else bodies.ref,
        body_angle=contacts.body_angle if bodies is None else bodies.angle,
    )
    diag = Diagnostics(
        flags=flags,
        max_neighbors=need_k.astype(jnp.int32),
        max_wall_contacts=need_kw.astype(jnp.int32),
        max_displacement=jnp.zeros((), particles.pos.dtype),
        n_rebuilds=jnp.ones((), jnp.int32),
        max_pairs=need_p.astype(jnp.int32),
    )
    return new, diag


def brute_force_pairs(pos, radius, active, skin, periods=()):
    """All pairs i != j with |x_j - x_i| < r_i + r_j + skin, O(N^2), any dimension; for tests.

    ``periods``: one entry per axis, the period [m] along it or None (missing entries: None),
    e.g. ``(L, None)`` for a domain periodic in x. numpy in, (N, N) bool out."""
    pos, radius, active = np.asarray(pos), np.asarray(radius), np.asarray(active)
    d = pos[None, :, :] - pos[:, None, :]
    for axis, period in enumerate(periods):
        if period:
            d[..., axis] -= period * np.round(d[..., axis] / period)
    reach = radius[:, None] + radius[None, :] + skin
    close = (np.sum(d * d, axis=-1) < reach**2) & active[:, None] & active[None, :]
    np.fill_diagonal(close, False)
    return close


