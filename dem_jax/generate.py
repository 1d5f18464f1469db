"""Particle generation: size distributions, polygon fills, lattice fills (seed, section 2:
"groups ... made from multiple independent subgroups, whose diameters, densities ... and
material properties can be independently specified according to selected probability
distributions ... constant, uniformly distributed or normally distributed, ... Ross and
Rambler [Rosin-Rammler]. Packed particle microstructures are built by filling user-specified
polygons with these particles.")

Randomness only through explicit ``jax.random`` keys; the same key gives the same particles.
Fills run on the host (numpy) before a simulation; they are not traced.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .particles import Particles, make_discs, make_superellipses
from .particles.superellipse import area_and_polar_moment, bounding_radius, check_ranges


@dataclasses.dataclass(frozen=True)
class SizeDistribution:
    """A diameter distribution [m].

    kind: "constant" (a), "uniform" (a = d_min, b = d_max), "normal" (a = mean, b = std,
    clipped to [lo, hi] by truncation), "rosin_rammler" (a = d63, the diameter below which
    63.2 % of the particles lie by number, b = spread exponent n; F(d) = 1 - exp(-(d/a)^b),
    truncated to [lo, hi]).
    """

    kind: str
    a: float
    b: float = 0.0
    lo: float = 0.0
    hi: float = math.inf

    def __post_init__(self):
        kinds = ("constant", "uniform", "normal", "rosin_rammler")
        if self.kind not in kinds:
            raise ValueError(f"SizeDistribution.kind must be one of {kinds}; got {self.kind!r}")
        if not self.a > 0:
            raise ValueError(f"SizeDistribution.a must be > 0 [m]; got {self.a}")
        if self.kind == "uniform" and not self.b > self.a:
            raise ValueError(f"SizeDistribution uniform: d_max (b={self.b}) must exceed d_min (a={self.a})")
        if self.kind in ("normal", "rosin_rammler") and not self.b > 0:
            raise ValueError(f"SizeDistribution {self.kind}: b must be > 0; got {self.b}")
        if self.kind == "normal" and not self.lo > 0 and math.isinf(self.hi):
            object.__setattr__(self, "lo", max(1e-12, self.a - 3 * self.b))
        if not self.hi > self.lo:
            raise ValueError(f"SizeDistribution: hi={self.hi} must exceed lo={self.lo}")

    @property
    def d_max(self) -> float:
        if self.kind == "constant":
            return self.a
        if self.kind == "uniform":
            return self.b
        return self.hi if math.isfinite(self.hi) else (self.a + 6 * self.b if self.kind == "normal" else self.a * 10)

    def sample(self, key, n: int) -> np.ndarray:
        """n diameters [m] (numpy float64)."""
        if self.kind == "constant":
            return np.full(n, self.a)
        if self.kind == "uniform":
            return np.asarray(jax.random.uniform(key, (n,), jnp.float32, self.a, self.b), np.float64)
        if self.kind == "normal":
            z = jax.random.truncated_normal(key, (self.lo - self.a) / self.b, (self.hi - self.a) / self.b, (n,))
            return self.a + self.b * np.asarray(z, np.float64)
        # Rosin-Rammler: F(d) = 1 - exp(-(d / d63)^n), sampled by inversion within [lo, hi]
        cdf = lambda d: 1.0 - math.exp(-((d / self.a) ** self.b)) if math.isfinite(d) else 1.0
        u = np.asarray(jax.random.uniform(key, (n,), minval=cdf(self.lo), maxval=cdf(self.hi)), np.float64)
        return self.a * (-np.log1p(-u)) ** (1.0 / self.b)


def constant(d):
    return SizeDistribution("constant", d)


def uniform(d_min, d_max):
    return SizeDistribution("uniform", d_min, d_max)


def normal(mean, std, lo=0.0, hi=math.inf):
    return SizeDistribution("normal", mean, std, lo, hi)


def rosin_rammler(d63, spread, lo=0.0, hi=math.inf):
    return SizeDistribution("rosin_rammler", d63, spread, lo, hi)


@dataclasses.dataclass(frozen=True)
class Subgroup:
    """Part of a particle group: ``fraction`` of the group's particles (by number).

    sizes: the diameter of a disc; for a super-ellipse its major axis 2 s.
    aspect, sharpness: a number or a distribution (:class:`SizeDistribution`, for example
      ``uniform(0.4, 0.8)``) of the super-ellipse's A in [0.1, 1] and n in [2, 20]; the
      defaults 1 and 2 give discs.
    orientation: "random" (uniform in [0, pi)) or an angle [rad] every particle takes.
    """

    sizes: SizeDistribution
    fraction: float = 1.0
    density: float = 2500.0  # [kg/m^3]
    material: int = 0
    aspect: object = 1.0
    sharpness: object = 2.0
    orientation: object = "random"

    @property
    def round(self) -> bool:
        return self.aspect == 1.0 and self.sharpness == 2.0

    def draw_shapes(self, key, n: int):
        """(aspect, sharpness, angle), each (n,) numpy."""
        ka, kn, ko = jax.random.split(key, 3)
        draw = lambda v, k: v.sample(k, n) if isinstance(v, SizeDistribution) else np.full(n, float(v))
        if self.orientation == "random":
            angle = np.asarray(jax.random.uniform(ko, (n,), minval=0.0, maxval=np.pi), np.float64)
        else:
            angle = np.full(n, float(self.orientation))
        return draw(self.aspect, ka), draw(self.sharpness, kn), angle


def _inside_polygon(p, poly):
    """Even-odd rule; p (M, 2), poly (P, 2) -> (M,) bool."""
    x, y = p[:, 0:1], p[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = ((y0 <= y) != (y1 <= y)) & (x < x0 + (y - y0) * (x1 - x0) / np.where(y1 != y0, y1 - y0, 1e-300))
    return np.sum(crosses, axis=1) % 2 == 1


def _edge_distance(p, poly):
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a
    t = np.clip(np.einsum("mpk,pk->mp", p[:, None, :] - a[None], e) / np.sum(e * e, 1), 0, 1)
    q = a[None] + t[..., None] * e[None]
    return np.min(np.linalg.norm(p[:, None, :] - q, axis=2), axis=1)


def _mean_area(group: Subgroup, key, samples: int = 4096, bounding: bool = False) -> float:
    """Mean solid area [m^2] of a subgroup's particles, or of their bounding circles (by sampling)."""
    size = group.sizes.sample(key, samples)
    aspect, sharp, _ = group.draw_shapes(jax.random.fold_in(key, 1), samples)
    if bounding:
        return float(np.mean(np.pi * bounding_radius(size / 2, aspect * size / 2, sharp) ** 2))
    return float(np.mean(np.asarray(area_and_polar_moment(size / 2, aspect * size / 2, sharp)[0])))


def fill_polygon(
    key,
    polygon,
    groups: Sequence[Subgroup],
    count: Optional[int] = None,
    area_fraction: Optional[float] = None,
    max_tries: int = 200,
    dtype=None,
) -> Particles:
    """Fill a polygon with particles drawn from ``groups``, with no overlaps (random sequential
    addition, largest first, of each particle's bounding circle against the others' and the
    polygon's edges). Discs unless a subgroup gives a shape; then every particle is a
    super-ellipse (the round ones with A = 1, n = 2) and the fill is loose: settle it.

    Args:
      key: jax.random key. polygon: (P, 2) [m] vertices in order.
      groups: subgroups whose ``fraction`` (by number) sum to 1.
      count: number of discs; or area_fraction: the target solid fraction of the polygon.
      max_tries: random positions tried per disc before the fill is declared full.
    Raises:
      ValueError naming the argument when the target cannot be met (random sequential
      addition jams near an area fraction of 0.55; denser beds are made by settling).
    """
    poly = np.asarray(polygon, np.float64)
    if poly.ndim != 2 or poly.shape[0] < 3 or poly.shape[1] != 2:
        raise ValueError(f"fill_polygon: polygon must be (P >= 3, 2); got shape {poly.shape}")
    area = 0.5 * abs(np.dot(poly[:, 0], np.roll(poly[:, 1], -1)) - np.dot(poly[:, 1], np.roll(poly[:, 0], -1)))
    fractions = np.array([g.fraction for g in groups], np.float64)
    if np.any(fractions < 0) or not np.isclose(fractions.sum(), 1.0):
        raise ValueError(f"fill_polygon: Subgroup fractions must be >= 0 and sum to 1; got {fractions.tolist()}")
    if (count is None) == (area_fraction is None):
        raise ValueError("fill_polygon: give exactly one of count and area_fraction")
    if area_fraction is not None and not 0 < area_fraction < 1:
        raise ValueError(f"fill_polygon: area_fraction must lie in (0, 1); got {area_fraction}")

    k_sizes, k_pos = jax.random.split(key)
    keys = jax.random.split(k_sizes, len(groups))
    if count is None:  # estimate from the mean disc area, then trim to the target fraction
        mean_area = sum(f * _mean_area(g, k) for f, g, k in zip(fractions, groups, keys))
        count = int(math.ceil(1.2 * area_fraction * area / mean_area)) + 8
    counts = np.floor(fractions * count).astype(int)
    counts[np.argmax(fractions)] += count - counts.sum()
    size = np.concatenate([g.sizes.sample(k, c) for g, k, c in zip(groups, keys, counts)])
    dens = np.concatenate([np.full(c, g.density) for g, c in zip(groups, counts)])
    mat = np.concatenate([np.full(c, g.material) for g, c in zip(groups, counts)])
    shaped = not all(g.round for g in groups)
    aspect, sharp, angle = (np.concatenate(v) for v in zip(*[g.draw_shapes(jax.random.fold_in(k, 1), c)
                                                              for g, k, c in zip(groups, keys, counts)]))
    if shaped:
        check_ranges(size / 2, aspect, sharp)
    d = 2 * bounding_radius(size / 2, aspect * size / 2, sharp)  # the bounding circles are placed
    if area_fraction is not None:  # keep the first particles (in a random order) up to the target area
        perm = np.asarray(jax.random.permutation(k_pos, len(d)))
        d, size, dens, mat, aspect, sharp, angle = (v[perm] for v in (d, size, dens, mat, aspect, sharp, angle))
        solid = np.asarray(area_and_polar_moment(size / 2, aspect * size / 2, sharp)[0])
        keep = np.searchsorted(np.cumsum(solid), area_fraction * area) + 1
        d, size, dens, mat, aspect, sharp, angle = (v[:keep] for v in (d, size, dens, mat, aspect, sharp, angle))
    order = np.argsort(-d, kind="stable")
    d, size, dens, mat, aspect, sharp, angle = (v[order] for v in (d, size, dens, mat, aspect, sharp, angle))

    rng = np.random.default_rng(np.asarray(jax.random.key_data(k_pos)).ravel())
    lo, hi = poly.min(0), poly.max(0)
    cell = d.max()
    grid: dict = {}
    placed = np.zeros((len(d), 2))
    for i, di in enumerate(d):
        r = di / 2
        fits = bool(np.all(hi - lo >= di))  # a polygon narrower than the particle takes none
        for _ in range(max(1, max_tries // 20) if fits else 0):
            cand = rng.uniform(lo + r, hi - r, (20, 2))
            ok = _inside_polygon(cand, poly) & (_edge_distance(cand, poly) >= r)
            for c in cand[ok]:
                gx, gy = int((c[0] - lo[0]) // cell), int((c[1] - lo[1]) // cell)
                near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in grid.get((gx + dx, gy + dy), ())]
                if not near or np.all(np.linalg.norm(placed[near] - c, axis=1) >= r + d[near] / 2):
                    placed[i] = c
                    grid.setdefault((gx, gy), []).append(i)
                    break
            else:
                continue
            break
        else:
            what = f"count={count}" if area_fraction is None else f"area_fraction={area_fraction}"
            raise ValueError(
                f"fill_polygon: the polygon is full after {i} of {len(d)} discs ({what}); random sequential "
                "addition jams near an area fraction of 0.55: ask for fewer discs, a larger polygon, or fill "
                "loosely and settle under gravity"
            )
    if shaped:
        return make_superellipses(placed, size / 2, aspect, sharp, angle=angle, density=dens, material=mat, dtype=dtype)
    return make_discs(placed, d / 2, density=dens, material=mat, dtype=dtype)


def _lattice_draws(key, n, width, d_min, d_max, pitch, dim):
    """(sites per row, diameters (n,) uniform in [d_min, d_max], jitters (n, dim) [m] that keep
    each particle inside its lattice cell of side ``pitch``)."""
    per_row = int(np.floor(width / pitch))
    if per_row < 1:
        raise ValueError(f"width={width} m holds no lattice site of pitch {pitch} m")
    k1, k2 = jax.random.split(key)
    d = np.asarray(jax.random.uniform(k1, (n,), minval=d_min, maxval=d_max), np.float64)
    jitter = np.asarray(jax.random.uniform(k2, (n, dim), minval=-0.5, maxval=0.5), np.float64)
    return per_row, d, jitter * (pitch - d)[:, None] * 0.9


def lattice_discs(
    key,
    n: int,
    lo,
    width: float,
    d_min: float,
    d_max: float,
    density: float = 2500.0,
    gap: float = 0.05,
    dtype=None,
) -> Particles:
    """``n`` discs with diameters uniform in [d_min, d_max] on a square lattice of pitch
    (1 + gap) d_max, rows of ``width`` [m] filled from ``lo`` upwards; no overlaps.

    The key (jax.random) decides the diameters and a small jitter.
    """
    pitch = (1 + gap) * d_max
    per_row, d, jitter = _lattice_draws(key, n, width, d_min, d_max, pitch, 2)
    i = np.arange(n)
    pos = np.stack([(i % per_row + 0.5) * pitch, (i // per_row + 0.5) * pitch], axis=1)
    pos = pos + np.asarray(lo, np.float64) + jitter
    return make_discs(pos, d / 2, density=density, dtype=dtype)


def lattice_spheres(key, n: int, lo, width: float, d_min: float, d_max: float, density: float = 2500.0,
                    pitch: Optional[float] = None, dtype=None):
    """``n`` spheres with diameters uniform in [d_min, d_max] on a cubic lattice of ``pitch``
    [m] (default 1.05 d_max), square layers of side ``width`` [m] filled from the corner ``lo``
    (3,) upwards; no overlaps. The key (jax.random) decides the diameters and a small jitter."""
    from .particles.spheres import make_spheres

    pitch = 1.05 * d_max if pitch is None else pitch
    if pitch < d_max:
        raise ValueError(f"lattice_spheres: pitch={pitch} m is below d_max={d_max} m: the spheres would overlap")
    per_row, d, jitter = _lattice_draws(key, n, width, d_min, d_max, pitch, 3)
    i = np.arange(n)
    site = np.stack([i % per_row, (i // per_row) % per_row, i // per_row**2], axis=1)
    pos = (site + 0.5) * pitch + np.asarray(lo, np.float64) + jitter
    return make_spheres(pos, d / 2, density=density, dtype=dtype)


def cylinder_lattice(centre, radius: float, length: float, pitch: float, axis: str = "y", clearance: float = 0.0,
                     above: float = -math.inf) -> np.ndarray:
    """(M, 3) [m] the sites of a cubic lattice of ``pitch`` [m] inside a cylinder of ``radius``
    and ``length`` [m] about ``axis`` ("x", "y" or "z") through ``centre`` (3,), lowest first
    (by z, then x, then y), each site's cell (a cube of side ``pitch`` about it) ``clearance``
    [m] or more inside the mantle, within the ends, and above the height ``above`` [m]. Along
    the axis the sites sit at half a pitch and then whole pitches from one end, so a slice
    periodic over ``length`` keeps the pitch across its seam."""
    if axis not in ("x", "y", "z"):
        raise ValueError(f"cylinder_lattice: axis={axis!r} must be 'x', 'y' or 'z'")
    if not (radius > 0 and length > 0 and pitch > 0):
        raise ValueError(f"cylinder_lattice: radius, length and pitch must be > 0; got {radius}, {length}, {pitch}")
    a = "xyz".index(axis)
    across = [d for d in range(3) if d != a]
    reach = radius - clearance - 0.5 * math.sqrt(2) * pitch  # the cell's corners stay inside
    half = max(0, int(np.floor(reach / pitch))) if reach > 0 else -1
    span = np.arange(-half, half + 1) * pitch
    u, v = (w.ravel() for w in np.meshgrid(span, span, indexing="ij"))
    disc = np.hypot(u, v) <= reach
    u, v = u[disc], v[disc]
    along = (np.arange(int(np.floor(length / pitch))) + 0.5) * pitch - 0.5 * length
    sites = np.zeros((len(along) * len(u), 3))
    sites[:, a] = np.repeat(along, len(u))
    sites[:, across[0]], sites[:, across[1]] = np.tile(u, len(along)), np.tile(v, len(along))
    sites = sites + np.asarray(centre, np.float64)
    sites = sites[sites[:, 2] - 0.5 * pitch >= above]
    return sites[np.lexsort((sites[:, 1], sites[:, 0], sites[:, 2]))]


def cylinder_spheres(key, n: int, centre, radius: float, length: float, d_min: float, d_max: float,
                     axis: str = "y", density: float = 2500.0, pitch: Optional[float] = None, clearance: float = 0.0,
                     dtype=None):
    """``n`` spheres with diameters uniform in [d_min, d_max] on the lowest ``n`` sites of
    :func:`cylinder_lattice` (pitch default 1.05 d_max): a loose fill of a drum (axis y) or a
    silo (axis z) to settle under gravity along -z, every sphere ``clearance`` [m] or more
    inside the mantle. No overlaps; the key (jax.random) decides the diameters and a small
    jitter. Raises ValueError (with the number that fits) when n sites do not fit."""
    from .particles.spheres import make_spheres

    pitch = 1.05 * d_max if pitch is None else pitch
    if pitch < d_max:
        raise ValueError(f"cylinder_spheres: pitch={pitch} m is below d_max={d_max} m: the spheres would overlap")
    sites = cylinder_lattice(centre, radius, length, pitch, axis, clearance)
    if n > len(sites):
        raise ValueError(f"cylinder_spheres: {n} spheres do not fit: a cylinder of radius {radius} m (clearance "
                         f"{clearance} m) and length {length} m holds {len(sites)} lattice sites of pitch {pitch} m")
    _, d, jitter = _lattice_draws(key, n, pitch, d_min, d_max, pitch, 3)
    return make_spheres(sites[:n] + jitter, d / 2, density=density, dtype=dtype)


def settle(
    particles: Particles,
    walls,
    params,
    domain_lo,
    domain_hi,
    tol: float = 1e-4,
    max_steps: int = 200_000,
    check_every: int = 2_000,
    dt: Optional[float] = None,
    progress: bool = False,
    bodies=None,
    periodic_x: bool = False,
    max_overlap: float = 0.05,
    periodic_y: bool = False,
) -> Particles:
    """Relax a loose fill under gravity inside ``walls`` until it is at rest.

    Runs in chunks of ``check_every`` steps (dem_jax.run, capacities grown as needed) until the
    mean kinetic energy per particle is below ``tol`` times the energy of lifting a mean
    particle by a mean diameter, m g d. Returns the settled particles with zero velocities.

    Args:
      particles: discs or super-ellipses (walls: segments) or spheres (walls: Planes).
      domain_lo, domain_hi: (x, y[, z]) [m] the box of the cell grid (must hold the fill).
      dt: [s] default dem_jax.stable_timestep for these particles and params.
      bodies: the bodies that segments of ``walls`` belong to (held still: give them no motion).
      periodic_x, periodic_y: the domain is periodic along x or y (SimConfig.periodic_x, periodic_y).
      max_overlap: the largest initial overlap accepted, a fraction of the radius (dem_jax.run).
    Raises:
      ValueError when the fill is still moving after ``max_steps`` (raise max_steps or tol, or
      add damping: lower eps).
    """
    from .simulate import run
    from .state import make_config
    from .timestep import stable_timestep

    act = np.asarray(particles.active)
    m = float(np.mean(np.asarray(particles.mass)[act]))
    d = float(np.mean(2 * np.asarray(particles.radius)[act]))
    g = float(np.linalg.norm(np.asarray(params.gravity)))
    if not g > 0:
        raise ValueError("settle: params.gravity is zero; nothing makes the fill settle")
    threshold = tol * m * g * d
    config = make_config(particles, dt or stable_timestep(particles, params), domain_lo, domain_hi, walls=walls,
                         periodic_x=periodic_x, periodic_y=periodic_y)
    state, done = particles, 0
    while done < max_steps:
        res = run(state, params, config, check_every, walls=walls, bodies=bodies if done == 0 else None, grow=True,
                  progress=progress, max_overlap=max_overlap)
        state, config, done = res.state, res.config, done + check_every
        p = state.particles
        a = np.asarray(p.active)
        spin2 = np.asarray(p.omega) ** 2
        spin2 = spin2.sum(axis=1) if spin2.ndim == 2 else spin2  # 3-D: (N, 3)
        ke = 0.5 * np.asarray(p.mass) * np.sum(np.asarray(p.vel) ** 2, axis=1) + 0.5 * np.asarray(p.inertia) * spin2
        if np.mean(ke[a]) < threshold:
            return p.replace(vel=jnp.zeros_like(p.vel), omega=jnp.zeros_like(p.omega))
    raise ValueError(
        f"settle: the fill still moves after max_steps={max_steps} (mean kinetic energy {np.mean(ke[a]):.3g} J "
        f"> tol * m g d = {threshold:.3g} J); raise max_steps or tol, or lower eps for more damping"
    )


def _clip_above(poly: np.ndarray, y0: float) -> np.ndarray:
    """The part of the convex-or-not polygon ``poly`` (P, 2) above the line y = y0 (Sutherland-
    Hodgman against one half-plane); empty (0, 2) when none is."""
    out = []
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        ina, inb = a[1] >= y0, b[1] >= y0
        if ina:
            out.append(a)
        if ina != inb:
            t = (y0 - a[1]) / (b[1] - a[1])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 2)


def pour(key, polygon, groups: Sequence[Subgroup], count: int, walls, params, domain_lo, domain_hi,
         layer_fraction: float = 0.35, dtype=None, **settle_kw) -> Particles:
    """``count`` particles poured into ``polygon`` in layers, for beds denser than one random
    fill can place (blocky or elongated particles, whose bounding circles jam early): each layer
    fills the part of the polygon above the bed so far (its bounding circles at
    ``layer_fraction`` of that area, at most what is left) and the whole is settled under gravity
    (which must point down, -y) inside ``walls`` before the next. ``settle_kw``: :func:`settle`'s
    (dt, tol, max_steps, check_every, bodies, progress). Returns the settled particles.

    Raises ValueError when the space above the bed cannot take another particle."""
    poly = np.asarray(polygon, np.float64)
    fractions = np.array([g.fraction for g in groups], np.float64)
    keys = jax.random.split(key, len(groups) + 1)
    mean_bound = sum(f * _mean_area(g, k, bounding=True) for f, g, k in zip(fractions, groups, keys))
    bed, left, layer = None, count, 0
    while left > 0:
        top = -np.inf if bed is None else float(np.max(np.asarray(bed.pos[:, 1] + bed.radius)))
        region = poly if bed is None else _clip_above(poly, top)
        area = 0.0 if len(region) < 3 else 0.5 * abs(np.dot(region[:, 0], np.roll(region[:, 1], -1))
                                                     - np.dot(region[:, 1], np.roll(region[:, 0], -1)))
        n = min(left, int(layer_fraction * area / mean_bound))
        full = f"pour: {count - left} of {count} particles poured and the space above the bed is full; " \
               "a larger polygon or fewer particles"
        if n < 1:
            raise ValueError(full)
        try:
            new = fill_polygon(jax.random.fold_in(keys[-1], layer), region, groups, count=n, dtype=dtype)
        except ValueError as e:  # the sliver above a nearly full polygon
            raise ValueError(full) from e
        both = new if bed is None else jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), bed, new)
        # the bed settled so far rests on its contacts (overlaps of a few per cent of a radius)
        bed = settle(both, walls, params, domain_lo, domain_hi, max_overlap=0.05 if bed is None else 0.5, **settle_kw)
        left -= n
        layer += 1
    return bed
