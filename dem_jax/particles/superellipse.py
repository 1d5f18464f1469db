"""Super-ellipses (the seed's eq. 1): the particle |x|^n + |y / A|^n = s^n in its body frame.

A particle has semi-axes a = s along its body x and b = A s along its body y, sharpness n
(2: an ellipse; large: a rounded rectangle) and an orientation angle theta, which the
integrator carries. Discs are the case n = 2, A = 1, so discs and super-ellipses mix in one run.

**Support function.** The shape is the unit ball of the weighted n-norm ||(x/a, y/b)||_n, so
its support function in the body-frame direction (cos psi, sin psi) is the dual q-norm
(q = n / (n - 1)):  H(psi) = (|a cos psi|^q + |b sin psi|^q)^(1/q), and the support point (the
boundary point farthest along the direction) is its gradient.

**Overlap (narrow phase).** For a pair i, j with centres c_i, c_j, the overlap is the minimum
translation distance, by the separating-axis theorem

    delta = min over unit u of  f(u) = H_i(u) + H_j(-u) - (c_j - c_i) . u,

positive in contact (the penetration depth) and minus the gap otherwise. The minimising u is
the contact normal (from i to j); the support points s_i of i along u and s_j of j along -u
are the deepest points, delta = (s_i - s_j) . u, and the lever arms are s_i - c_i and
s_j - c_j. By the envelope theorem, the force -k delta u with those lever arms is exactly the
gradient of k delta^2 / 2 in the positions and angles, so the elastic contact conserves energy
and angular momentum. The minimisation runs over the angle alpha of u from the centre line:
``START_DIRECTIONS`` evaluations of f over the half circle facing the partner (and the centre
line and each body's axis facing the partner), then ``NEWTON_STEPS`` safeguarded Newton steps
on f'(alpha) = 0 inside the bracket around the best start (bisection wherever Newton would
leave it or has not halved |f'|), then one differentiable Newton step from the converged
angle, which gives the implicit-function derivative of the normal. Accuracy against the
iteration count: docs/particle-shapes.md.

**Walls.** Against a straight segment the exact minimum translation distance: the segment's
normal (a face contact) or the same minimisation with an end point for partner (a vertex
contact), whichever overlaps less (:func:`_segment_contact`). Against an arc the normal is the
radial direction through the particle's centre and delta = H(u) - distance (exact for a disc;
for a super-ellipse the error is of order s^2 / R for an arc of radius R).

Masses are per unit depth: area 4 a b Gamma(1 + 1/n)^2 / Gamma(1 + 2/n) and polar moment
rho (a^3 b + a b^3) (4 / n^2) Gamma(3/n) Gamma(1/n) / Gamma(1 + 4/n).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import gammaln

from ..space import fold, near_pairs, safe_unit
from ..walls.segments import INTERIOR, closest_on_walls, joint_shadowed
from .discs import PairGeometry, Particles, wall_candidates

MIN_ASPECT, MAX_ASPECT = 0.1, 1.0
MIN_SHARPNESS, MAX_SHARPNESS = 2.0, 20.0
START_DIRECTIONS = 8  # evaluations of f over the half circle facing the partner
NEWTON_STEPS = 24  # safeguarded Newton steps on f'(alpha) = 0
TINY = 1e-12  # |cos|, |sin| below this count as 0 in the support function's curvature
ANGLE_TOLERANCE = 0.02  # [rad] a miss: f'' <= 0 at the end, or a last Newton step above this


# --- construction ---------------------------------------------------------------------------


def area_and_polar_moment(a, b, n):
    """(area [m^2], integral of x^2 + y^2 over the shape [m^4]) of the super-ellipse with
    semi-axes a, b and sharpness n (broadcasting; jax arrays: differentiable in a, b, n;
    numpy or numbers: float64 numpy)."""
    if any(isinstance(v, jax.Array) for v in (a, b, n)):
        lgam, exp = gammaln, jnp.exp
    else:
        lgam, exp = np.vectorize(math.lgamma), np.exp
        a, b, n = (np.asarray(v, np.float64) for v in (a, b, n))
    lg = lgam(1.0 + 1.0 / n)
    area = 4.0 * a * b * exp(2.0 * lg - lgam(1.0 + 2.0 / n))
    unit_x2 = 4.0 / n**2 * exp(lgam(3.0 / n) + lgam(1.0 / n) - lgam(1.0 + 4.0 / n))
    return area, (a**3 * b + a * b**3) * unit_x2


def area_ratio(aspect, sharpness) -> float:
    """The area of a super-ellipse over that of the disc of its major axis (exactly 1 for a disc)."""
    if (aspect, sharpness) == (1.0, 2.0):
        return 1.0
    return float(area_and_polar_moment(1.0, aspect, sharpness)[0]) / math.pi


def bounding_radius(a, b, n):
    """Largest distance [m] of the boundary from the centre (a >= b): by Hoelder's inequality
    a (1 + (b/a)^p)^(1/p) with p = 2n / (n - 2) (a for n = 2). numpy or jax, no gradient."""
    if any(isinstance(v, jax.Array) for v in (a, b, n)):
        p = 2.0 * n / jnp.maximum(n - 2.0, 0.0)
    else:
        with np.errstate(divide="ignore"):
            p = 2.0 * np.asarray(n, np.float64) / (np.asarray(n, np.float64) - 2.0)
    with np.errstate(divide="ignore", over="ignore"):
        return a * (1.0 + (b / a) ** p) ** (1.0 / p)


def check_ranges(semi, aspect, sharpness) -> None:
    """ValueError naming the first particle whose s, A or n (host arrays) is out of range."""
    checks = (("semi", semi, 0.0, np.inf, "the semi-major axis s [m]"),
              ("aspect", aspect, MIN_ASPECT, MAX_ASPECT, "A = b / a"),
              ("sharpness", sharpness, MIN_SHARPNESS, MAX_SHARPNESS, "n"))
    for name, v, lo, hi, what in checks:
        v = np.asarray(v, np.float64)
        bad = ~np.isfinite(v) | (v < lo) | (v > hi) | ((v <= 0) if lo == 0 else False)
        if np.any(bad):
            k = int(np.flatnonzero(np.broadcast_to(bad, v.shape).ravel())[0]) if v.ndim else 0
            low = "> 0" if lo == 0 else f">= {lo}"
            raise ValueError(f"super-ellipse {name} ({what}) must be {low} and <= {hi}; "
                             f"particle {k} has {np.ravel(v)[k] if v.ndim else float(v)}")


def make_superellipses(pos, semi, aspect=1.0, sharpness=2.0, angle=0.0, density: float = 2500.0, vel=None,
                       omega=None, material=None, active=None, depth: float = 1.0, dtype=None) -> Particles:
    """Build a :class:`Particles` of uniform-density super-ellipses (``shape="superellipse"``).

    Args:
      pos: (N, 2) [m] centres. semi: (N,) or scalar, s [m], the semi-axis along the body x.
      aspect: A = b / s in [0.1, 1] (the body-y semi-axis is A s). sharpness: n in [2, 20].
      angle: (N,) or scalar [rad] orientation of the body x axis.
      density, vel, omega, material, active, depth, dtype: as :func:`make_discs`.
    semi, aspect, sharpness, angle and density may be traced (jax.grad through the mass and
    the moment of inertia); the bounding radius carries no derivative.
    """
    dtype = dtype or jnp.zeros(()).dtype
    pos = jnp.asarray(pos, dtype)
    n = pos.shape[0]
    if not any(isinstance(v, jax.core.Tracer) for v in (semi, aspect, sharpness)):
        check_ranges(semi, aspect, sharpness)
    full = lambda v: jnp.broadcast_to(jnp.asarray(v, dtype), (n,))
    a, shape_a, power = full(semi), full(aspect), full(sharpness)
    b = a * shape_a
    area, polar = area_and_polar_moment(a, b, power)
    rho = full(density) * depth
    radius = bounding_radius(jax.lax.stop_gradient(a), jax.lax.stop_gradient(b), jax.lax.stop_gradient(power))
    return Particles(
        pos=pos,
        vel=jnp.zeros((n, 2), dtype) if vel is None else jnp.asarray(vel, dtype),
        angle=full(angle),
        omega=jnp.zeros((n,), dtype) if omega is None else jnp.asarray(omega, dtype),
        radius=radius,
        mass=rho * area,
        inertia=rho * polar,
        material=jnp.asarray(np.zeros(n) if material is None else material, jnp.int32),
        active=jnp.asarray(np.ones(n, bool) if active is None else active, bool),
        semi_axes=jnp.stack([a, b], axis=1),
        sharpness=power,
        shape="superellipse",
    )


# --- the support function -------------------------------------------------------------------


class _Shape(NamedTuple):
    """Per-slot shape values of one side of a pair (each array of the batch's shape)."""

    q: jnp.ndarray  # n / (n - 1)
    log_a: jnp.ndarray
    log_b: jnp.ndarray
    cap_a: jnp.ndarray  # a^q TINY^(q - 2): the curvature term's value at |cos psi| = TINY
    cap_b: jnp.ndarray
    cos: jnp.ndarray  # of the orientation angle
    sin: jnp.ndarray


def _shape(a, b, n, angle) -> _Shape:
    q = n / (n - 1.0)
    la, lb = jnp.log(a), jnp.log(b)
    lt = (q - 2.0) * math.log(TINY)
    return _Shape(q, la, lb, jnp.exp(q * la + lt), jnp.exp(q * lb + lt), jnp.cos(angle), jnp.sin(angle))


def _power_terms(log_scale, cap, x, q):
    """|k x|^q and |k x|^q / x (exactly 0 at x = 0, with finite derivatives there) and
    |k x|^q / x^2 (``cap``, its value at |x| = 1e-12, below that), k = exp(log_scale)."""
    zero = x == 0
    safe = jnp.where(zero, 1.0, x)
    t = jnp.where(zero, 0.0, jnp.exp(q * (log_scale + jnp.log(jnp.abs(safe)))))
    t_x = t / safe
    return t, t_x, jnp.where(jnp.abs(x) < TINY, cap, t_x / safe)


def _support(sh: _Shape, ux, uy, order: int):
    """H along the world direction u and, to ``order``, H' and H'' (derivatives in the
    direction's angle); with order 3 also the support point (px, py) in the body frame."""
    c, s = ux * sh.cos + uy * sh.sin, uy * sh.cos - ux * sh.sin  # u in the body frame
    q = sh.q
    ta, ta_c, ta_cc = _power_terms(sh.log_a, sh.cap_a, c, q)  # |a c|^q, / c, / c^2
    tb, tb_s, tb_ss = _power_terms(sh.log_b, sh.cap_b, s, q)
    total = ta + tb
    h = jnp.exp(jnp.log(total) / q)
    if order == 0:
        return h
    ratio = (c * tb_s - s * ta_c) / total
    dh = h * ratio
    ddh = h * ((1.0 - q) * ratio**2 + (tb_ss * (q * c * c - 1.0) + ta_cc * (q * s * s - 1.0)) / total)
    if order < 3:
        return h, dh, ddh
    return h, dh, ddh, ta_c * h / total, tb_s * h / total


def _world(sh: _Shape, px, py):
    """A body-frame vector in the world frame."""
    return px * sh.cos - py * sh.sin, px * sh.sin + py * sh.cos


def _rotate(ux, uy, c, s):
    return ux * c - uy * s, ux * s + uy * c


def _objective(shapes, ux, uy, d, order):
    """f(alpha) = sum of the shapes' H along u - dist cos(alpha) and (order 2) its first two
    alpha-derivatives; u = rot(n_d, alpha), ``d`` = (dist, cos alpha, sin alpha)."""
    dist, ca, sa = d
    if order == 0:
        return sum(_support(sh, ux, uy, 0) for sh in shapes) - dist * ca
    parts = [_support(sh, ux, uy, 2) for sh in shapes]
    f = sum(p[0] for p in parts) - dist * ca
    df = sum(p[1] for p in parts) + dist * sa
    ddf = sum(p[2] for p in parts) + dist * ca
    return f, df, ddf


def _facing_axis(sh: _Shape, nx, ny):
    """(cos, sin) of the angle from n to the body axis direction (+-x, +-y) closest to n."""
    ca, sa = sh.cos * nx + sh.sin * ny, sh.sin * nx - sh.cos * ny  # cos, sin from n to the body x axis
    # the four axes are the x axis turned by k pi / 2; take the k that brings it nearest to n
    c4 = jnp.stack([ca, -sa, -ca, sa])
    s4 = jnp.stack([sa, ca, -sa, -ca])
    k = jnp.argmax(c4, axis=0)
    return jnp.take_along_axis(c4, k[None], 0)[0], jnp.take_along_axis(s4, k[None], 0)[0]


def minimise_overlap(shapes, nx, ny, dist, starts: int = START_DIRECTIONS, steps: int = NEWTON_STEPS):
    """The minimum-translation overlap of the shapes' Minkowski sum with a point at distance
    ``dist`` along (nx, ny): min over alpha of f(alpha) (module docstring).

    shapes: one or two :class:`_Shape` (a point partner has none of its own). nx, ny, dist:
    the unit centre line and the distance [m]. starts, steps: the start directions over the
    half circle (the centre line and each shape's facing axis are tried too) and the Newton steps.
    Returns (ux, uy, converged): the unit normal, with the implicit-function derivative, and
    whether the minimiser met ``ANGLE_TOLERANCE``.
    """
    half = np.pi / starts
    grid = (np.arange(starts) - (starts - 1) / 2) * half
    grid = np.concatenate([[0.0], grid[np.abs(grid) > 1e-12]])  # the centre line is always tried
    best_f, best_a = None, None
    for alpha in grid.tolist():  # Python floats: weakly typed, they keep float32 runs float32
        ca, sa = math.cos(alpha), math.sin(alpha)
        ux, uy = _rotate(nx, ny, ca, sa)
        f = _objective(shapes, ux, uy, (dist, ca, sa), 0)
        if best_f is None:
            best_f, best_a = f, jnp.full_like(f, alpha)
        else:
            better = f < best_f
            best_f, best_a = jnp.where(better, f, best_f), jnp.where(better, alpha, best_a)
    for sh in shapes:  # the face normal of each shape that faces the partner: face contacts sit there
        ca, sa = _facing_axis(sh, nx, ny)
        ux, uy = _rotate(nx, ny, ca, sa)
        f = _objective(shapes, ux, uy, (dist, ca, sa), 0)
        better = f < best_f
        best_f, best_a = jnp.where(better, f, best_f), jnp.where(better, jnp.arctan2(sa, ca), best_a)
    nx_s, ny_s, dist_s = (jax.lax.stop_gradient(v) for v in (nx, ny, dist))
    frozen = jax.lax.stop_gradient(tuple(shapes))
    x = jax.lax.stop_gradient(best_a)
    round_off = 64 * float(jnp.finfo(x.dtype).eps)

    def newton(_, carry):
        """One safeguarded Newton step on f'(alpha) = 0 in the bracket [lo, hi]: Newton where
        it stays in the bracket and the last step at least halved |f'| (or |f'| is at round-off),
        bisection otherwise (so near the kinks of blocky shapes, where f'' is huge and Newton
        creeps, the bracket still halves)."""
        x, lo, hi, last_df = carry
        ca, sa = jnp.cos(x), jnp.sin(x)
        ux, uy = _rotate(nx_s, ny_s, ca, sa)
        _, df, ddf = _objective(frozen, ux, uy, (dist_s, ca, sa), 2)
        lo, hi = jnp.where(df < 0, x, lo), jnp.where(df < 0, hi, x)
        trial = x - df / jnp.where(ddf > 0, ddf, 1.0)
        settled = jnp.abs(df) <= round_off * dist_s  # |f'| [m] at round-off: stay
        ok = (ddf > 0) & (trial >= lo) & (trial <= hi) & ((jnp.abs(df) <= 0.5 * last_df) | settled)
        return jnp.where(ok, trial, 0.5 * (lo + hi)), lo, hi, jnp.abs(df)

    x, lo, hi, _ = jax.lax.fori_loop(0, steps, newton, (x, x - half, x + half, jnp.full_like(x, jnp.inf)))
    x = jax.lax.stop_gradient(x)
    ca, sa = jnp.cos(x), jnp.sin(x)
    ux, uy = _rotate(nx, ny, ca, sa)
    _, df, ddf = _objective(shapes, ux, uy, (dist, ca, sa), 2)
    step = jnp.where(ddf > 0, df / jnp.where(ddf > 0, ddf, 1.0), 0.0)  # value ~0; derivative: -df_x / ddf
    converged = ((ddf > 0) & (jnp.abs(jax.lax.stop_gradient(step)) < ANGLE_TOLERANCE)) | (hi - lo < 1e-6)
    step = step - jax.lax.stop_gradient(step)
    return _rotate(ux, uy, jnp.cos(step), -jnp.sin(step)) + (converged,)


# --- pair and wall geometry -----------------------------------------------------------------


def _arms(rx, ry, nx, ny):
    """Normal and tangential components of a lever arm (t = (-n_y, n_x))."""
    return rx * nx + ry * ny, -rx * ny + ry * nx


def _pair(dx, dy, mask, si: _Shape, sj: _Shape, share, starts: int = START_DIRECTIONS,
          steps: int = NEWTON_STEPS) -> PairGeometry:
    """Geometry of pairs i, j (broadcasting arrays) with centre offset (dx, dy) = c_j - c_i;
    the contact point is relative to c_i. ``share`` places it in the overlap (discs: r_i / (r_i + r_j))."""
    nx, ny, d = safe_unit(dx, dy, mask)
    ux, uy, converged = minimise_overlap((si, sj), nx, ny, d, starts, steps)
    hi, _, _, pxi, pyi = _support(si, ux, uy, 3)
    hj, _, _, pxj, pyj = _support(sj, ux, uy, 3)
    rix, riy = _world(si, pxi, pyi)  # s_i - c_i
    rjx, rjy = _world(sj, -pxj, -pyj)  # s_j - c_j: the support point of j along -u
    overlap = hi + hj - (dx * ux + dy * uy)
    arm_i, off_i = _arms(rix, riy, ux, uy)
    arm_j, off_j = _arms(rjx, rjy, ux, uy)
    li, lj = jnp.hypot(rix, riy), jnp.hypot(rjx, rjy)
    return PairGeometry(
        nx=ux, ny=uy, overlap=overlap, touching=mask & (overlap > 0),
        arm_i=arm_i, arm_j=-arm_j, r_eff=li * lj / (li + lj),
        cx=rix - share * overlap * ux, cy=riy - share * overlap * uy,
        off_i=off_i, off_j=off_j, converged=converged | ~mask,
    )


def _side(particles: Particles, k) -> _Shape:
    sa = particles.semi_axes
    return _shape(sa[k, 0], sa[k, 1], particles.sharpness[k], particles.angle[k])


def _mirror_slots(j, mask):
    """For each (N, K) slot (i, k) with partner j: the slot k' of row j that holds i, and
    whether it exists (a symmetric list, as the neighbour build makes, has every one)."""
    rows = jnp.arange(j.shape[0])[:, None, None]
    hit = (j[j] == rows) & mask[j] & mask[..., None]  # (N, K, K): row j's slots that hold i
    return jnp.argmax(hit, axis=-1), jnp.any(hit, axis=-1)


def _mirrored(g: PairGeometry, dx, dy) -> PairGeometry:
    """The geometry of pair (i, j) seen from j: the normal reversed, the lever arms exchanged,
    the contact point (relative to c_i) made relative to c_j = c_i + (dx, dy)."""
    return g.replace(nx=-g.nx, ny=-g.ny, arm_i=g.arm_j, arm_j=g.arm_i, off_i=-g.off_j, off_j=-g.off_i,
                     cx=g.cx - dx, cy=g.cy - dy)


def pair_geometry(pos, particles: Particles, j, mask, config) -> PairGeometry:
    """Geometry of the (N, K) neighbour slots of super-ellipses (and discs among them); the
    arguments as :func:`dem_jax.particles.discs.pair_geometry` (the angles are the particles').

    The narrow phase runs once per pair: on the slots with i < j (and any slot whose mirror
    is missing), packed into N K / 2 lanes; the mirror slots take the result seen from the
    other side, so the pair forces are exactly opposite. ``j`` must be a symmetric list (each
    pair in both rows, as the neighbour build gives); slots beyond the N K / 2 lanes of a list
    that is not are reported as not converged, never computed wrongly.
    """
    n, k = j.shape
    x, y = pos[:, 0], pos[:, 1]
    dx = fold(x[j] - x[:, None], 0, config)
    dy = fold(y[j] - y[:, None], 1, config)
    rows = jnp.broadcast_to(jnp.arange(n)[:, None], j.shape)
    mirror, paired = _mirror_slots(j, mask)
    primary = mask & ((rows < j) | ~paired)
    lanes = (n * k + 1) // 2
    rank = jnp.cumsum(primary.ravel()).reshape(j.shape) - 1  # lane of each primary slot
    at = jnp.nonzero(primary.ravel(), size=lanes, fill_value=0)[0]
    live = jnp.arange(lanes) <= rank.ravel()[-1]
    pi, pj = rows.ravel()[at], j.ravel()[at]
    r = particles.radius
    g = _pair(dx.ravel()[at], dy.ravel()[at], live, _side(particles, pi), _side(particles, pj), r[pi] / (r[pi] + r[pj]))
    lane = jnp.where(primary, rank, rank[j, mirror])
    take = lambda v: v[jnp.clip(lane, 0, lanes - 1)]
    g = jax.tree_util.tree_map(take, g)
    g = jax.tree_util.tree_map(lambda own, other: jnp.where(primary, own, other), g, _mirrored(g, -dx, -dy))  # a mirror slot's lane is seen from its partner
    fits = lane < lanes
    g = g.replace(touching=mask & fits & (g.overlap > 0), converged=(g.converged & fits) | ~mask)
    return g.replace(cx=x[:, None] + g.cx, cy=y[:, None] + g.cy)


def _segment_contact(sh: _Shape, px, py, ax, ay, bx, by):
    """The minimum-translation contact of a particle (centre p, shape ``sh``) with the straight
    segment a-b: (ux, uy, overlap, feature, converged).

    The overlap of the projections along u is max(g_a(u), g_b(u)), g_e(u) = H(u) - (e - p) . u,
    so its minimum lies at the segment's normal (feature INTERIOR: the face) or at a minimum
    of g_a or g_b (END_A, END_B: a vertex); the three candidates are compared by that overlap.
    """
    ex, ey = bx - ax, by - ay
    length = jnp.sqrt(ex * ex + ey * ey)
    lx, ly = -ey / length, ex / length
    flip = jnp.where((ax - px) * lx + (ay - py) * ly < 0, -1.0, 1.0)  # the normal from p towards the line
    cands = [(lx * flip, ly * flip, jnp.ones_like(px, bool))]
    for vx, vy in ((ax, ay), (bx, by)):
        nx, ny, d = safe_unit(vx - px, vy - py, jnp.ones_like(px, bool))
        cands.append(minimise_overlap((sh,), nx, ny, d))

    def overlap(ux, uy):
        return _support(sh, ux, uy, 0) - jnp.minimum((ax - px) * ux + (ay - py) * uy, (bx - px) * ux + (by - py) * uy)

    best = None
    for feature, (ux, uy, ok) in enumerate(cands):  # INTERIOR, END_A, END_B in that order
        f = overlap(ux, uy)
        if best is None:
            best = (ux, uy, f, jnp.full(jnp.shape(px), feature, jnp.int32), ok)
        else:
            take = f < best[2]
            best = tuple(jnp.where(take, new, old) for new, old in zip((ux, uy, f, feature, ok), best))
    return best


def wall_geometry(pos, particles: Particles, walls, pid, sid, shadowed: bool = False):
    """Geometry of the (Mw,) particle-wall slots of super-ellipses; see
    :func:`dem_jax.particles.discs.wall_geometry` for the returns and ``shadowed``.

    Straight segments: the exact minimum-translation contact (:func:`_segment_contact`), and
    at a joint the disc rule with the contact's feature in place of the closest point's: a
    vertex contact at a joined end is handed to the joined segment when that segment's own
    contact is with its face, or is with the same vertex and it has the lower index. Arcs: the
    normal through the closest point to the centre (module docstring) and the disc rule.
    """
    n, s = pos.shape[0], walls.n
    p = jnp.minimum(pid, n - 1)
    seg = jnp.minimum(sid, s - 1)
    px, py = pos[p, 0], pos[p, 1]
    sh = _side(particles, p)
    a, b = walls.a, walls.b
    ux, uy, overlap, feature, converged = _segment_contact(sh, px, py, a[seg, 0], a[seg, 1], b[seg, 0], b[seg, 1])
    end = jnp.clip(feature - 1, 0, 1)
    k = walls.joint[seg, end]
    kk = jnp.maximum(k, 0)
    _, _, _, k_feature, _ = _segment_contact(sh, px, py, a[kk, 0], a[kk, 1], b[kk, 0], b[kk, 1])
    same_vertex = k_feature == walls.joint_end[seg, end]
    handed = (feature != INTERIOR) & (k >= 0) & ((k_feature == INTERIOR) | (same_vertex & (kk < seg)))
    arc = walls.bulge[seg] != 0
    qx, qy, arc_feature = closest_on_walls(px, py, walls, seg)
    handed = jnp.where(arc, joint_shadowed(px, py, walls, seg, arc_feature), handed)
    live = (sid < s) & ~handed
    real = (sid < s) if shadowed else live
    rnx, rny, dist = safe_unit(qx - px, qy - py, real)  # arcs: the radial normal
    ux, uy = jnp.where(arc, rnx, ux), jnp.where(arc, rny, uy)
    h, _, _, bx, by = _support(sh, ux, uy, 3)
    overlap = jnp.where(arc, h - dist, overlap)
    rx, ry = _world(sh, bx, by)
    arm, off = _arms(rx, ry, ux, uy)
    g = PairGeometry(
        nx=ux, ny=uy, overlap=overlap, touching=live & (overlap > 0),
        arm_i=arm, arm_j=jnp.zeros_like(arm), r_eff=jnp.hypot(rx, ry),
        cx=px + rx - overlap * ux, cy=py + ry - overlap * uy,
        off_i=off, off_j=jnp.zeros_like(off), converged=converged | arc | ~real,
    )
    return p, seg, live, g


# --- door checks (host) ---------------------------------------------------------------------


def max_initial_overlap(particles: Particles) -> float:
    """Largest pair overlap / the pair's smaller semi-minor axis over the active particles
    (host; candidates by bounding circles, then the narrow phase)."""
    act = np.flatnonzero(np.asarray(particles.active))
    pos = np.asarray(particles.pos, np.float64)
    i, j = near_pairs(pos[act], np.asarray(particles.radius, np.float64)[act])
    if i.size == 0:
        return 0.0
    i, j = act[i], act[j]
    d = pos[j] - pos[i]
    b = np.asarray(particles.semi_axes)[:, 1]
    g = jax.jit(_pair)(d[:, 0], d[:, 1], np.ones(i.size, bool), _side(particles, i), _side(particles, j),
                       np.full(i.size, 0.5))
    return float(np.max(np.asarray(g.overlap) / np.minimum(b[i], b[j]), initial=0.0))


def max_initial_wall_overlap(particles: Particles, walls) -> tuple[float, int, int]:
    """(largest particle-wall overlap / semi-minor axis, its particle, its segment) over the
    active particles and every segment at its given position (host; candidates by bounding
    circles, then the narrow phase); (0, -1, -1) without overlaps. The contacts counted are
    those the force path feels: one handed to the joined segment at a joint is measured there
    (its own vertex-direction overlap against an arc is no penetration depth)."""
    i, seg = wall_candidates(particles, walls)
    if i.size == 0:
        return 0.0, -1, -1
    _, _, live, g = jax.jit(wall_geometry)(particles.pos, particles, walls, i, seg)
    frac = np.where(np.asarray(live), np.asarray(g.overlap), 0.0) / np.asarray(particles.semi_axes)[i, 1]
    k = int(np.argmax(frac))
    return (float(frac[k]), int(i[k]), int(seg[k])) if frac[k] > 0 else (0.0, -1, -1)


# --- host references: boundary points and the brute-force overlap ----------------------------


def boundary_points(a, b, n, angle=0.0, center=(0.0, 0.0), m: int = 256) -> np.ndarray:
    """(m, 2) [m] points on the boundary of one super-ellipse, counter-clockwise (numpy), for
    drawing and for :func:`reference_overlap`, at equal steps of the polar angle."""
    t = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    rad = (np.abs(c / a) ** n + np.abs(s / b) ** n) ** (-1.0 / n)
    x, y = rad * c, rad * s
    ca, sa = np.cos(angle), np.sin(angle)
    return np.stack([center[0] + x * ca - y * sa, center[1] + x * sa + y * ca], axis=1)


def _dense_boundary(a, b, n, angle, center, m):
    """Boundary points at equal polar angles and at equal steps of the parameter t of
    (a sgn(cos t) |cos t|^(2/n), b sgn(sin t) |sin t|^(2/n)): dense at the tips and the corners."""
    t = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    x, y = a * np.sign(c) * np.abs(c) ** (2.0 / n), b * np.sign(s) * np.abs(s) ** (2.0 / n)
    ca, sa = np.cos(angle), np.sin(angle)
    classic = np.stack([center[0] + x * ca - y * sa, center[1] + x * sa + y * ca], axis=1)
    return np.concatenate([boundary_points(a, b, n, angle, center, m), classic])


def _min_over_directions(along, directions: int):
    """(min f, best u, second): ``along(phi)`` minimised over ``directions`` angles and refined
    twice; ``second`` is the best local minimum at least 10 degrees from the first."""
    phi = np.linspace(0.0, 2.0 * np.pi, directions, endpoint=False)
    f = along(phi)
    k = int(np.argmin(f))
    step = 2 * np.pi / directions
    is_min = (f <= np.roll(f, 1)) & (f <= np.roll(f, -1))
    far = np.abs((phi - phi[k] + np.pi) % (2 * np.pi) - np.pi) > np.radians(10)
    second = float(f[is_min & far].min()) if np.any(is_min & far) else np.inf
    best = phi[k]
    for _ in range(2):
        fine = best + np.linspace(-step, step, 101)
        ff = along(fine)
        best, step = fine[int(np.argmin(ff))], 2 * step / 100
    return float(along(np.array([best]))[0]), float(np.cos(best)), float(np.sin(best)), second


def reference_overlap(shape_i, shape_j, dx, dy, points: int = 2000, directions: int = 720):
    """Brute-force minimum-translation overlap of two super-ellipses (host, numpy): each
    boundary sampled at 2 ``points`` points (equal polar angles and equal steps of the classic
    parameter), the overlap along every one of ``directions`` directions by the extreme
    projections of the samples, the best refined twice on finer direction grids. shape_*:
    (a, b, n, angle); (dx, dy) [m] = c_j - c_i. Returns (overlap, nx, ny, second): ``second``
    is the overlap of the best local minimum at least 10 degrees from the first (inf if none:
    an ambiguity measure)."""
    pi = _dense_boundary(*shape_i, (0.0, 0.0), points)
    pj = _dense_boundary(*shape_j, (dx, dy), points)

    def along(phi):
        u = np.stack([np.cos(phi), np.sin(phi)])
        return (pi @ u).max(0) - (pj @ u).min(0)

    return _min_over_directions(along, directions)


def reference_wall_overlap(shape, a, b, points: int = 2000, directions: int = 720):
    """Brute-force minimum-translation overlap of a super-ellipse centred at the origin
    (shape = (a, b, n, angle)) with the straight segment a-b ((2,) each [m]); returns as
    :func:`reference_overlap`. The segment's extreme projections are its end points."""
    pts = _dense_boundary(*shape, (0.0, 0.0), points)
    ends = np.stack([a, b])

    def along(phi):
        u = np.stack([np.cos(phi), np.sin(phi)])
        return (pts @ u).max(0) - (ends @ u).min(0)

    return _min_over_directions(along, directions)


def pair_overlap(shape_i, shape_j, dx, dy, starts: int = START_DIRECTIONS, steps: int = NEWTON_STEPS):
    """The narrow phase on a batch of pairs (broadcasting arrays; shape_* = (a, b, n, angle)):
    (overlap [m], nx, ny, converged). For studies and tests; the force path uses
    :func:`pair_geometry`."""
    g = _pair(dx, dy, jnp.ones(jnp.shape(dx), bool), _shape(*shape_i), _shape(*shape_j), 0.5, starts, steps)
    return g.overlap, g.nx, g.ny, g.converged


def random_contact_poses(rng, aspect: float, sharpness: float, count: int, depth=(-0.05, 0.25)):
    """``count`` random pose pairs of two super-ellipses of this aspect and sharpness (host):
    semi-major axes in [0.7, 1.3] mm, random orientations and centre-line directions, and the
    distance set (by bisection on the narrow phase) for an overlap drawn uniformly from
    ``depth`` times the smaller semi-minor axis. Returns (shape_i, shape_j, dx, dy) as numpy
    arrays, shape_* = (a, b, n, angle)."""
    a = rng.uniform(0.7e-3, 1.3e-3, (2, count))
    b = aspect * a
    n = np.full((2, count), float(sharpness))
    th = rng.uniform(0.0, 2 * np.pi, (2, count))
    phi = rng.uniform(0.0, 2 * np.pi, count)
    target = rng.uniform(*depth, count) * np.minimum(b[0], b[1])
    si, sj = (a[0], b[0], n[0], th[0]), (a[1], b[1], n[1], th[1])
    lo, hi = np.zeros(count), bounding_radius(a[0], b[0], sharpness) + bounding_radius(a[1], b[1], sharpness) + b.max()
    overlap = jax.jit(lambda d: pair_overlap(si, sj, d * np.cos(phi), d * np.sin(phi))[0])
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        deeper = np.asarray(overlap(mid)) > target
        lo, hi = np.where(deeper, mid, lo), np.where(deeper, hi, mid)
    d = 0.5 * (lo + hi)
    return si, sj, d * np.cos(phi), d * np.sin(phi)
