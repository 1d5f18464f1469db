"""Cell-list neighbour search into fixed-capacity slot arrays, O(N).

Build (jittable, fixed shapes):
  1. cell id of each active particle on a grid of ``cell_size`` (>= 2 r_max + skin);
     inactive rows go to a sentinel cell past the grid;
  2. argsort by cell id; each cell's particles are a contiguous run [start, start + count)
     of the sorted order (``cell_capacity`` bounds the run that is read);
  3. each particle reads the runs of its 3 x 3 neighbouring cells: 9 * cell_capacity
     candidates, kept when |x_j - x_i| < r_i + r_j + skin;
  4. kept candidates are compacted into K slots with a prefix count and a scatter.
Counts above the capacities set overflow bits (never a silent drop) and the value needed is
recorded. Wall segments are searched by brute force over particles x segments at each
rebuild; the pairs within reach go into one global list of ``max_wall_contacts`` slots, so
the per-step wall work scales with the particles near walls, not with N.

After a rebuild the history (the tangential spring) of every pair that persists is carried
over from its old slot (matched by partner id); new pairs start at zero.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .errors import Diagnostics, ErrorCode
from .geometry import closest_point
from .particles import Particles
from .space import minimum_image_dx
from .state import Contacts, SimConfig, Walls


def compact(candidates, keep, capacity: int, fill: int):
    """Pack the kept candidates of each row into ``capacity`` slots.

    Args:
      candidates: (N, M) int32. keep: (N, M) bool. capacity: slots per row. fill: pad value.
    Returns:
      (N, capacity) int32 packed indices (fill where empty) and (N,) int32 counts (which may
      exceed capacity: that is an overflow the caller must flag).
    """
    n = candidates.shape[0]
    rank = jnp.cumsum(keep, axis=1, dtype=jnp.int32)
    slot = jnp.where(keep & (rank <= capacity), rank - 1, capacity)
    rows = jnp.arange(n, dtype=jnp.int32)[:, None]
    packed = jnp.full((n, capacity + 1), fill, jnp.int32)
    packed = packed.at[rows, slot].set(candidates.astype(jnp.int32), mode="drop")
    return packed[:, :capacity], rank[:, -1]


def cell_coords(pos, config: SimConfig):
    nx, ny = config.grid_shape
    lo = jnp.asarray(config.domain_lo, pos.dtype)
    c = jnp.floor((pos - lo) / config.cell_size).astype(jnp.int32)
    cx = jnp.mod(c[:, 0], nx) if config.periodic_x else jnp.clip(c[:, 0], 0, nx - 1)
    cy = jnp.clip(c[:, 1], 0, ny - 1)
    return cx, cy


def neighbor_candidates(pos, active, config: SimConfig):
    """Candidate partners of every particle from the 3x3 cells around it.

    Returns (cand (N, 9C) int32, valid (N, 9C) bool, max cell occupancy () int32).
    """
    n = pos.shape[0]
    nx, ny = config.grid_shape
    n_cells = nx * ny
    cap = config.cell_capacity
    cx, cy = cell_coords(pos, config)
    cid = jnp.where(active, cx + nx * cy, n_cells)
    order = jnp.argsort(cid).astype(jnp.int32)
    sorted_cid = cid[order]
    bounds = jnp.searchsorted(sorted_cid, jnp.arange(n_cells + 1, dtype=cid.dtype)).astype(jnp.int32)
    start, count = bounds[:-1], bounds[1:] - bounds[:-1]

    off = jnp.array([-1, 0, 1], jnp.int32)
    ncx = cx[:, None, None] + off[None, :, None]  # (N, 3, 1)
    ncy = cy[:, None, None] + off[None, None, :]  # (N, 1, 3)
    if config.periodic_x:
        ncx = jnp.mod(ncx, nx)
        ok_x = jnp.ones_like(ncx, bool)
    else:
        ok_x = (ncx >= 0) & (ncx < nx)
    ok = ok_x & (ncy >= 0) & (ncy < ny)
    ncell = jnp.where(ok, ncx + nx * ncy, 0).reshape(n, 9)
    ok = ok.reshape(n, 9)
    lane = jnp.arange(cap, dtype=jnp.int32)
    at = start[ncell][:, :, None] + lane  # (N, 9, C)
    valid = ok[:, :, None] & (lane < count[ncell][:, :, None])
    cand = order[jnp.minimum(at, n - 1)]
    return cand.reshape(n, 9 * cap), valid.reshape(n, 9 * cap), jnp.max(count)


def build_neighbors(particles: Particles, config: SimConfig):
    """Neighbour slots (N, K) of every particle, padding N; plus diagnostics."""
    pos, r, active = particles.pos, particles.radius, particles.active
    n = pos.shape[0]
    cand, valid, occupancy = neighbor_candidates(pos, active, config)
    dx = minimum_image_dx(pos[cand, 0] - pos[:, None, 0], config)
    dy = pos[cand, 1] - pos[:, None, 1]
    reach = r[:, None] + r[cand] + config.skin
    rows = jnp.arange(n, dtype=jnp.int32)[:, None]
    keep = valid & (cand != rows) & active[:, None] & (dx * dx + dy * dy < reach * reach)
    idx, counts = compact(cand, keep, config.max_neighbors, n)
    return idx, jnp.max(counts), occupancy


def build_wall_list(particles: Particles, walls: Walls, config: SimConfig):
    """The (particle, segment) pairs closer than r + skin, packed into one global list.

    Returns (pid (Mw,), sid (Mw,)) int32 with Mw = ``config.max_wall_contacts`` (empty slots
    hold N and S) and the number of pairs found. The list is in ascending order of the key
    pid * S + sid, which makes history matching a binary search.
    """
    n, s = particles.n, walls.n
    mw = config.max_wall_contacts
    if s == 0:
        return jnp.full((mw,), n, jnp.int32), jnp.full((mw,), 0, jnp.int32), jnp.zeros((), jnp.int32)
    px, py = particles.pos[:, 0:1], particles.pos[:, 1:2]
    qx, qy, _ = closest_point(
        px, py, walls.a[None, :, 0], walls.a[None, :, 1], walls.b[None, :, 0], walls.b[None, :, 1], walls.bulge[None]
    )
    dx, dy = qx - px, qy - py
    reach = particles.radius[:, None] + config.skin
    near = (particles.active[:, None] & (dx * dx + dy * dy < reach * reach)).reshape(-1)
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


def rebuild(particles: Particles, walls: Walls, contacts: Contacts, config: SimConfig, bodies=None):
    """New contact slots for the current positions, history carried over; the body poses of
    the build are recorded for the skin check of moving walls.

    Returns (Contacts, Diagnostics of this build).
    """
    n, s = particles.n, walls.n
    idx, need_k, occupancy = build_neighbors(particles, config)
    pid, sid, need_kw = build_wall_list(particles, walls, config)
    flags = (
        jnp.where(need_k > config.max_neighbors, ErrorCode.NEIGHBOR_OVERFLOW, 0)
        | jnp.where(occupancy > config.cell_capacity, ErrorCode.CELL_OVERFLOW, 0)
        | jnp.where(need_kw > config.max_wall_contacts, ErrorCode.WALL_OVERFLOW, 0)
    ).astype(jnp.int32)
    new = Contacts(
        nbr_idx=idx,
        nbr_xi=carry_history(idx, contacts.nbr_idx, contacts.nbr_xi, n),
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
        max_cell_occupancy=occupancy.astype(jnp.int32),
        max_wall_contacts=need_kw.astype(jnp.int32),
        max_displacement=jnp.zeros((), particles.pos.dtype),
        n_rebuilds=jnp.ones((), jnp.int32),
    )
    return new, diag


def brute_force_pairs(pos, radius, active, skin, period_x=None):
    """All pairs i != j with |x_j - x_i| < r_i + r_j + skin, O(N^2); for tests. numpy in/out."""
    pos, radius, active = np.asarray(pos), np.asarray(radius), np.asarray(active)
    dx = pos[None, :, 0] - pos[:, None, 0]
    if period_x:
        dx = dx - period_x * np.round(dx / period_x)
    dy = pos[None, :, 1] - pos[:, None, 1]
    reach = radius[:, None] + radius[None, :] + skin
    close = (dx**2 + dy**2 < reach**2) & active[:, None] & active[None, :]
    np.fill_diagonal(close, False)
    return close


