"""Binned fields and flows of the seed's toolkit (section 3), 2-D: the mixing and segregation
index, surface bins of wall forces (and along a chain of segments), mass flow through a sample
line, square bins fixed or moving with a boundary object, granular temperature and
collision-intensity maps. Pure, jittable; units SI (per unit depth)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..state import SimConfig, SimState
from .balances import contact_pairs


def segregation_index(pos, value, active, lo, hi, bin_size: float, smooth: float = 0.0, weights=None):
    """The seed's mixing or segregation index (section 3.2): 0 mixed, 1 fully segregated.

    The local mean v_g of a particle property ``value`` (a size, a density, a species 0/1) in
    square bins g of ``bin_size`` [m] over lo..hi; the occupancy-weighted standard deviation of
    v_g about the global mean V, scaled by its value for fully segregated material (every bin
    one particle's value: the standard deviation of the values themselves),

        I = sqrt(sum_g n_g (v_g - V)^2 / sum_g n_g) / sqrt(sum_i w_i (v_i - V)^2 / sum_i w_i).

    For two species (value 0/1) this is sigma(phi_g) / sqrt(Phi (1 - Phi)), phi_g the local
    fraction of species 1. A random mixture of n particles per bin gives about 1 / sqrt(n),
    not 0.

    With ``smooth`` = l > 0 [m] each particle counts in every bin centre g with the Gaussian
    weight exp(-|x - g|^2 / (2 l^2)) instead of only in its own bin: a smooth function of the
    positions, for gradients; it tends to the binned form as l -> 0 (keep l above ~bin / 20
    in float32: the weights of a bin's own particles must not underflow).

    pos: (N, 2) [m]; value: (N,) the property (any unit: the index has none); active: (N,)
    bool; weights: (N,) per-particle weight (mass for mass-weighted local means; default 1,
    by number).
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    nx, ny = (int(v) for v in np.maximum(1, np.ceil((hi - lo) / bin_size)))
    w = jnp.where(active, 1.0 if weights is None else weights, 0.0).astype(pos.dtype)
    total = jnp.maximum(jnp.sum(w), jnp.finfo(pos.dtype).tiny)
    v = jnp.asarray(value, pos.dtype)
    v = v - jnp.sum(w * v) / total  # about the global mean: no cancellation in the variances
    a = w * v
    if smooth > 0:
        gx = jnp.asarray(lo[0] + bin_size * (np.arange(nx) + 0.5), pos.dtype)
        gy = jnp.asarray(lo[1] + bin_size * (np.arange(ny) + 0.5), pos.dtype)
        kx = jnp.exp(-((pos[:, 0:1] - gx[None]) ** 2) / (2 * smooth**2))  # (N, nx)
        ky = jnp.exp(-((pos[:, 1:2] - gy[None]) ** 2) / (2 * smooth**2))  # (N, ny)
        n_g = jnp.einsum("i,ix,iy->xy", w, kx, ky).ravel()
        a_g = jnp.einsum("i,ix,iy->xy", a, kx, ky).ravel()
    else:
        c = jnp.floor((pos - jnp.asarray(lo, pos.dtype)) / bin_size).astype(jnp.int32)
        cell = jnp.clip(c[:, 0], 0, nx - 1) + nx * jnp.clip(c[:, 1], 0, ny - 1)
        n_g = jax.ops.segment_sum(w, cell, nx * ny)
        a_g = jax.ops.segment_sum(a, cell, nx * ny)
    occupied = n_g > 0
    local = jnp.where(occupied, a_g / jnp.where(occupied, n_g, 1.0), 0.0)
    spread = jnp.sum(w * v * v) / total
    ratio = jnp.sum(n_g * local**2) / jnp.maximum(jnp.sum(n_g), jnp.finfo(pos.dtype).tiny) / \
        jnp.where(spread > 0, spread, 1.0)
    ok = ratio > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, ratio, 1.0)), 0.0)  # double where: finite gradient at 0


def mixing_index(pos, species, active, lo, hi, bin_size: float, smooth: float = 0.0, weights=None):
    """Segregation of two species (``species`` (N,) 0/1, or a fraction in [0, 1]): the
    :func:`segregation_index` of the species, sigma(phi_g) / sqrt(Phi (1 - Phi)) with phi_g
    the local fraction of species 1 (by number, or by ``weights``, e.g. mass)."""
    return segregation_index(pos, species, active, lo, hi, bin_size, smooth, weights)


# --- the seed's measurement toolkit (section 3) -------------------------------------------


def surface_bins(state: SimState, params, config: SimConfig, bin_size: float, max_bins: int):
    """Contact forces collected in bins along every wall segment (seed, section 3: "the
    surfaces of each object are subdivided into sequences of equal sized bins").

    Each touching particle-wall contact (re-evaluated at this state, eqs. 2-3) adds the force
    it exerts on the wall to the bin of its contact point, at distance s along the chord from
    the segment's end a (bins of ``bin_size`` [m]; the seed uses d_min / 2; split arcs into
    short segments for arc-length bins). Returns (normal (S, max_bins), tangential (S,
    max_bins)) [N]: the component into the wall (> 0 pushing) and the one along a -> b.
    Contacts past ``max_bins`` land in the last bin.
    """
    p, w = state.particles, state.walls
    if w.n == 0:
        z = jnp.zeros((0, max_bins), p.pos.dtype)
        return z, z
    pair = contact_pairs(state, params, config)[1]
    fx, fy = -pair.fx, -pair.fy  # on the wall
    ex, ey = w.b[pair.seg, 0] - w.a[pair.seg, 0], w.b[pair.seg, 1] - w.a[pair.seg, 1]
    normal = fx * pair.geometry.nx + fy * pair.geometry.ny  # n points from the particle into the wall
    along = (fx * ex + fy * ey) / jnp.sqrt(ex * ex + ey * ey)
    g = pair.geometry
    return tuple(segment_bin_sum(w, pair.seg, g.cx, g.cy, g.touching, v, bin_size, max_bins) for v in (normal, along))


def segment_bin_sum(walls, seg, qx, qy, mask, values, bin_size: float, max_bins: int):
    """(S, max_bins) sums of per-contact ``values`` (Mw,) where ``mask``, in the bins of the
    contact points (qx, qy) along their segments ``seg`` (bins of ``bin_size`` [m] from the
    end a; past ``max_bins`` into the last)."""
    ax, ay = walls.a[seg, 0], walls.a[seg, 1]
    ex, ey = walls.b[seg, 0] - ax, walls.b[seg, 1] - ay
    s = ((qx - ax) * ex + (qy - ay) * ey) / jnp.sqrt(ex * ex + ey * ey)
    k = jnp.clip(jnp.floor(s / bin_size).astype(jnp.int32), 0, max_bins - 1)
    flat = jnp.where(mask, seg * max_bins + k, walls.n * max_bins)
    total = jax.ops.segment_sum(jnp.where(mask, values, 0.0), flat, walls.n * max_bins + 1)
    return total[:-1].reshape(walls.n, max_bins)


def chain_bins(per_segment, walls, chain, bin_size: float):
    """One bin sequence along a chain of segments (seed, section 3.1: "a sequence can follow
    the edges of several segments"), from :func:`surface_bins` output ``per_segment`` (S,
    max_bins) and the segment indices of the chain in order (each segment's bins are taken
    over its own length and reversed where the chain runs from its b to its a end; a
    segment's last, partial bin is kept).

    Returns (values (B,), s (B,) [m]: the arc length (chord length for arcs) of each bin's
    start along the chain, from the chain's first end). Host-side geometry (t = 0 ends).
    """
    a, b = np.asarray(walls.a0, np.float64), np.asarray(walls.b0, np.float64)
    chain = [int(k) for k in chain]
    if not chain:
        raise ValueError("chain_bins: give at least one segment")
    max_bins = per_segment.shape[1]
    forward = []
    for i, k in enumerate(chain):
        if i + 1 < len(chain):
            nxt = chain[i + 1]
            ends = {"a": a[k], "b": b[k]}
            touch = [e for e, q in ends.items() if min(np.linalg.norm(q - a[nxt]), np.linalg.norm(q - b[nxt])) < 1e-9]
            if not touch:
                raise ValueError(f"chain_bins: segments {k} and {nxt} share no end point")
            forward.append(touch[0] == "b")
        else:  # the last one continues from where the previous ended
            prev_end = (b if forward[-1] else a)[chain[-2]] if len(chain) > 1 else a[k]
            forward.append(np.linalg.norm(a[k] - prev_end) < 1e-9)
    values, starts, s0 = [], [], 0.0
    for k, fwd in zip(chain, forward):
        length = float(np.linalg.norm(b[k] - a[k]))
        n = min(max_bins, int(math.ceil(length / bin_size - 1e-9)))
        v = per_segment[k, :n]
        values.append(v if fwd else v[::-1])
        j = np.arange(n)
        if fwd:
            starts.append(s0 + j * bin_size)
        else:  # bin j from the a end covers [j b, min((j + 1) b, L)]; seen from the b end, reversed
            starts.append(s0 + length - np.minimum((j[::-1] + 1) * bin_size, length))
        s0 += length
    return jnp.concatenate(values), np.concatenate(starts)


def flow_through_line(pos0, pos1, mass, active, a, b):
    """Net mass [kg] whose centres crossed the sample line a-b between two states (positions
    pos0 -> pos1, (N, 2)), counted positive from the left of a -> b to its right. Divide by the
    time between the states for the mass flow rate (seed, section 3: "mass and velocity flow
    rates through arbitrary parts of the flow"); use states closer together than a particle
    takes to cross the line's length."""
    a, b = jnp.asarray(a, pos0.dtype), jnp.asarray(b, pos0.dtype)
    e = b - a
    side0 = e[0] * (pos0[:, 1] - a[1]) - e[1] * (pos0[:, 0] - a[0])  # > 0: left of a -> b
    side1 = e[0] * (pos1[:, 1] - a[1]) - e[1] * (pos1[:, 0] - a[0])
    crossed = (side0 > 0) != (side1 > 0)
    # where along the line did it cross? the step's intersection parameter along a -> b
    frac = side0 / jnp.where(crossed, side0 - side1, 1.0)
    x = pos0 + frac[:, None] * (pos1 - pos0)
    s = jnp.sum((x - a) * e, axis=1) / jnp.sum(e * e)
    on_line = crossed & (s >= 0) & (s <= 1) & active
    return jnp.sum(jnp.where(on_line, jnp.where(side0 > 0, 1.0, -1.0) * mass, 0.0))


def to_body_frame(state: SimState, points, body: int):
    """(..., 2) world points [m] in the frame of body ``body``: its reference point at the
    origin, axes turned with it (the frame of bins that move and rotate with an object)."""
    b = state.bodies
    c, s = jnp.cos(b.angle[body]), jnp.sin(b.angle[body])
    d = points - b.ref[body]
    return jnp.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def _grid(lo, hi, bin_size: float):
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    nx, ny = (int(v) for v in np.maximum(1, np.ceil((hi - lo) / bin_size)))
    return lo, nx, ny


def bin_index(points, mask, lo, hi, bin_size: float):
    """(cell (...,) int, (nx, ny)): the square bin of each point over lo..hi (the bins are
    ``bin_size`` [m] wide, cell = ix * ny + iy); points outside or masked out get nx * ny."""
    lo, nx, ny = _grid(lo, hi, bin_size)
    c = jnp.floor((points - jnp.asarray(lo, points.dtype)) / bin_size).astype(jnp.int32)
    inside = mask & jnp.all((c >= 0) & (c < jnp.asarray([nx, ny])), axis=-1)
    return jnp.where(inside, c[..., 0] * ny + c[..., 1], nx * ny), (nx, ny)


def grid_sum(values, cell, shape):
    """Sum ``values`` into the (nx, ny) bins of ``cell`` (from :func:`bin_index`)."""
    nx, ny = shape
    return jax.ops.segment_sum(values.ravel(), cell.ravel(), nx * ny + 1)[:-1].reshape(nx, ny)


def granular_temperature(state: SimState, lo, hi, bin_size: float, body=None):
    """Granular temperature [m^2/s^2] in square bins: T_g = <|v - <v>_bin|^2> / 2 over the
    particles of each bin (2-D: per degree of freedom), mass-weighted; (nx, ny) array, 0 where
    a bin holds fewer than 2 particles. With ``body`` the bins (lo..hi in that body's frame)
    move and rotate with it (seed, section 3.1)."""
    p = state.particles
    pos = p.pos if body is None else to_body_frame(state, p.pos, body)
    cell, (nx, ny) = bin_index(pos, p.active, lo, hi, bin_size)
    inside = cell < nx * ny
    m = jnp.where(inside, p.mass, 0.0)
    seg = lambda v: jax.ops.segment_sum(v, cell, nx * ny + 1)[:-1]
    mass, count = seg(m), seg(inside.astype(p.pos.dtype))
    mean_v = jnp.stack([seg(m * p.vel[:, 0]), seg(m * p.vel[:, 1])], axis=1) / jnp.maximum(mass, 1e-300)[:, None]
    dv = p.vel - mean_v[jnp.minimum(cell, nx * ny - 1)]
    t = seg(m * jnp.sum(dv * dv, axis=1)) / jnp.maximum(mass, 1e-300) / 2
    return jnp.where(count >= 2, t, 0.0).reshape(nx, ny)


def collision_intensity(state: SimState, params, config: SimConfig, lo, hi, bin_size: float, body=None):
    """Collision intensity [W/m^2, per metre of depth]: the power dissipated in contacts
    (dashpots and sliding friction, as :func:`contact_dissipation`) per unit area, in square
    bins over lo..hi (in ``body``'s frame when given: bins moving with the object), each
    contact's loss placed at its contact point. (nx, ny); its sum times the bin area is the
    dissipation inside the region. Record it with ``observe`` and average over time for the
    seed's Figure 9a."""
    pp, pw = contact_pairs(state, params, config)
    points = [jnp.stack([pp.geometry.cx, pp.geometry.cy], axis=-1)]
    losses, masks = [0.5 * pp.response.dissipation], [state.contacts.nbr_idx < state.particles.n]  # each pair in both rows
    if pw is not None:
        points.append(jnp.stack([pw.geometry.cx, pw.geometry.cy], axis=-1))
        losses.append(pw.response.dissipation)
        masks.append(pw.live)
    total = 0.0
    for q, loss, m in zip(points, losses, masks):
        q = q if body is None else to_body_frame(state, q, body)
        cell, shape = bin_index(q, m, lo, hi, bin_size)
        total = total + grid_sum(jnp.where(m, loss, 0.0), cell, shape)
    return total / bin_size**2
