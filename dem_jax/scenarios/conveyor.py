"""Idler-induced segregation on a conveyor belt (seed, section 8, Fig. 18).

A periodic slice, one idler spacing long, through the centre of a belt moving at
``belt_speed`` over idlers of ``idler_diameter`` ``idler_spacing`` apart: the belt wraps the
top of an idler at x = 0 (= the spacing, periodic) and hangs between idlers in a catenary
``sag`` deep at mid-span. The belt's shape stands still in the frame of the idlers; its surface
moves along itself at the belt speed (``Walls.vel`` on the straight pieces, a spin about the
idler's axis on the arcs over the idlers). Following the slice in time is following a patch
of ore along the belt: distance travelled = time x belt speed.

The ore: a binary mixture of discs ``d_large`` and ``d_large / size_ratio`` (seed: 2.5 and
1.25 cm, D = 2), the ratio of the large ones' total mass to the small ones' ``mass_ratio`` M,
mixed at random and ``depth`` deep (seed: 20 cm), moving with the belt from t = 0.

Outcomes, recorded every ``record_interval``: the seed's segregation index of the local
area-weighted mean diameter (section 3.2; bins of ``bin_diameters`` large diameters), the
signed separation (y_large - y_small) / depth of the two species' area centroids (> 0: the
large on top), the bed's mean x velocity, and every particle's height (the idler passages
show in them with period spacing / speed).

Our 2-D reading (the seed gives the belt, the idlers and the mixture; say it with every
result): discs of 2500 kg/m^3, mu = 0.5 and eps = 0.5 against discs and the belt; the belt
and the ore start together at the belt's speed; kn = 8e5 N/m per metre (about 1 % of the
small radius under the 20 cm bed); 20 steps per collision of the small pair.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from .. import generate, measure
from ..contact import ContactParams, make_params
from ..particles import Particles
from ..simulate import run
from ..state import SimConfig, SimState, join_walls, make_config, make_walls
from .files import Key
from .timing import RecordPlan, disc_step

G = 9.81
SETTLED_FRACTION = 0.82


@dataclasses.dataclass(frozen=True)
class Conveyor(RecordPlan):
    """The belt, the idlers, the ore and the run plan (SI units, masses per metre of depth;
    defaults: our reading of the seed's case, see the module doc)."""

    belt_speed: float = 3.0
    idler_spacing: float = 3.0
    idler_diameter: float = 0.1
    sag: float = 0.05
    depth: float = 0.2
    d_large: float = 0.025
    size_ratio: float = 2.0  # D
    mass_ratio: float = 1.0  # M
    density: float = 2500.0
    mu: float = 0.5
    eps: float = 0.5
    kn: float = 8e5
    steps_per_collision: int = 20
    duration: float = 100.0  # [s]; x belt_speed = distance travelled
    record_interval: float = 0.05  # [s]
    segments_per_span: int = 60
    bin_diameters: float = 2.0

    def __post_init__(self):
        bad = [k for k in ("belt_speed", "idler_spacing", "idler_diameter", "depth", "d_large", "density", "kn",
                           "duration", "record_interval", "bin_diameters", "mass_ratio") if not getattr(self, k) > 0]
        if not self.size_ratio >= 1:
            bad.append("size_ratio (>= 1: d_large over the small diameter)")
        if not self.sag >= 0:
            bad.append("sag (>= 0)")
        if self.steps_per_collision < 20 or self.segments_per_span < 4:
            bad.append("steps_per_collision (>= 20) / segments_per_span (>= 4)")
        if not self.mu >= 0 or not 0 < self.eps <= 1:
            bad.append("mu (>= 0) / eps (in (0, 1])")
        if bad:
            raise ValueError(f"Conveyor: invalid {', '.join(bad)}")
        if self.sag > 0.25 * self.idler_spacing:
            raise ValueError(f"Conveyor: sag={self.sag} m is more than a quarter of idler_spacing={self.idler_spacing} m: "
                             "no tensioned belt hangs so deep; lower the sag or widen the spacing")
        if self.idler_diameter >= 0.5 * self.idler_spacing:
            raise ValueError(f"Conveyor: idler_diameter={self.idler_diameter} m must be under half the "
                             f"idler_spacing={self.idler_spacing} m")
        if self.depth < 2 * self.d_large:
            raise ValueError(f"Conveyor: depth={self.depth} m holds fewer than two large diameters ({self.d_large} m)")

    @classmethod
    def small(cls, **kw) -> "Conveyor":
        """A small, quick case for tests: a 1 m span at 1 m/s (one idler a second), a 5 cm bed
        of 2 and 1 cm discs."""
        base = dict(belt_speed=1.0, idler_spacing=1.0, sag=0.02, depth=0.05, d_large=0.02, kn=4e5, duration=3.0,
                    record_interval=0.02, segments_per_span=30)
        return cls(**{**base, **kw})

    # ---- geometry and timing -------------------------------------------------------------

    @property
    def d_small(self) -> float:
        return self.d_large / self.size_ratio

    @property
    def idler_radius(self) -> float:
        return 0.5 * self.idler_diameter

    @property
    def catenary_a(self) -> float:
        """[m] the catenary's parameter a, y = a (cosh((x - L/2) / a) - 1) - sag, its ends at
        height 0 over the span L."""
        if self.sag == 0:
            return math.inf
        half = 0.5 * self.idler_spacing
        lo, hi = 1e-6 * half, 1e9 * half
        for _ in range(200):  # a (cosh(half / a) - 1) = sag, decreasing in a
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if mid * (math.cosh(half / mid) - 1) > self.sag else (lo, mid)
        return math.sqrt(lo * hi)

    def belt_height(self, x):
        """[m] the belt's catenary at x (0 <= x <= spacing); 0 at the idlers."""
        x = np.asarray(x, np.float64)
        if self.sag == 0:
            return np.zeros_like(x)
        a = self.catenary_a
        return a * (np.cosh((x - 0.5 * self.idler_spacing) / a) - 1) - self.sag

    @property
    def wrap_angle(self) -> float:
        """[rad] half the angle the belt wraps round an idler (the catenary's end slope)."""
        return 0.0 if self.sag == 0 else math.atan(math.sinh(0.5 * self.idler_spacing / self.catenary_a))

    @property
    def dt(self) -> float:
        return disc_step(self.kn, self.density, self.d_small, self.steps_per_collision)

    @property
    def bed_area(self) -> float:
        """[m^2] from the belt up to ``depth`` above the idlers' tops, over one span."""
        L = self.idler_spacing
        x = np.linspace(0, L, 2001)
        return float(np.trapezoid(self.depth - self.belt_height(x), x))

    @property
    def counts(self) -> tuple:
        """(n_large, n_small) for the mass ratio M (one density: the area ratio)."""
        solid = self.bed_area * SETTLED_FRACTION
        large = solid * self.mass_ratio / (1 + self.mass_ratio)
        return (int(round(large / (math.pi / 4 * self.d_large**2))),
                int(round((solid - large) / (math.pi / 4 * self.d_small**2))))

    def domain(self):
        return (0.0, -self.sag - 2 * self.d_large), (self.idler_spacing, self.depth + 12 * self.d_large)


def conveyor_params(conveyor: Conveyor, dtype=None) -> ContactParams:
    c = conveyor
    return make_params(kn=c.kn, mu=c.mu, eps=c.eps, mu_wall=c.mu, eps_wall=c.eps, n_materials=2, dtype=dtype)


def belt_walls(conveyor: Conveyor, speed=None, reach=None, dtype=None):
    """The belt over one span and ``reach`` [m] (default two large diameters) beyond it on each
    side (a periodic copy: a particle near x = 0 or x = spacing meets the belt it would meet
    there), its surface moving at ``speed`` (default the belt's) in the travel direction."""
    c = conveyor
    v = c.belt_speed if speed is None else float(speed)
    L, R, theta = c.idler_spacing, c.idler_radius, c.wrap_angle
    reach = 2 * c.d_large if reach is None else reach
    x_t = R * math.sin(theta)  # where the belt leaves the idler
    xs = np.linspace(x_t, L - x_t, c.segments_per_span + 1)
    ys = c.belt_height(xs) - c.belt_height(x_t) - R * (1 - math.cos(theta))  # meets the arc over the idler
    pts = np.stack([xs, ys], axis=1)
    pieces = []
    for shift in (-L, 0.0, L):
        p = pts + [shift, 0.0]
        keep = (p[1:, 0] > -reach) & (p[:-1, 0] < L + reach)
        if keep.any():
            a, b = p[:-1][keep], p[1:][keep]
            t = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
            pieces.append(make_walls(a, b, vel=v * t, dtype=dtype))
    if theta > 0:  # the arcs over the idlers at x = 0 and x = L, spinning with the belt
        for x0 in (0.0, L):
            a = [(x0 - x_t, -R * (1 - math.cos(theta)))]
            b = [(x0 + x_t, -R * (1 - math.cos(theta)))]
            pieces.append(make_walls(a, b, omega=[-v / R], center=[(x0, -R)], bulge=[-math.tan(theta / 2)],
                                     dtype=dtype))
    return join_walls(*pieces)


def prepare(conveyor: Conveyor, key, progress: bool = False, dtype=None) -> Particles:
    """The ore settled on the still belt, mixed at random (material 0 large, 1 small), then
    given the belt's speed."""
    c = conveyor
    n_l, n_s = c.counts
    L = c.idler_spacing
    gap = 0.6 * c.d_large
    loose = 0.33
    top = c.depth * SETTLED_FRACTION / loose + c.sag
    xs = np.linspace(0.5 * gap, L - 0.5 * gap, 41)
    bottom = np.stack([xs, c.belt_height(xs) + gap], axis=1)
    poly = np.concatenate([bottom, [[L - 0.5 * gap, top], [0.5 * gap, top]]])
    f = n_l / (n_l + n_s)
    groups = [generate.Subgroup(generate.constant(c.d_large), fraction=f, density=c.density, material=0),
              generate.Subgroup(generate.constant(c.d_small), fraction=1 - f, density=c.density, material=1)]
    loose_bed = generate.fill_polygon(key, poly, groups, count=n_l + n_s, dtype=dtype)
    lo, hi = c.domain()
    hi = (hi[0], max(hi[1], top + 2 * c.d_large))
    bed = generate.settle(loose_bed, belt_walls(c, speed=0.0, dtype=dtype), conveyor_params(c, dtype), lo, hi,
                          dt=c.dt, check_every=4_000, progress=progress, periodic_x=True)
    return bed.replace(vel=bed.vel.at[:, 0].set(c.belt_speed))


def config_for(conveyor: Conveyor, particles: Particles) -> SimConfig:
    """Adaptive rebuilds with a skin of half the small diameter (the whole bed travels at the
    belt's speed, so the lists are rebuilt every skin / (2 v dt) steps)."""
    lo, hi = conveyor.domain()
    return make_config(particles, conveyor.dt, lo, hi, skin=0.5 * conveyor.d_small, walls=belt_walls(conveyor),
                       periodic_x=True, max_neighbors=12)


def make_observe(conveyor: Conveyor):
    """observe(state, params) -> {"index", "separation", "vx" [m/s], "y" (N,) [m]} (module doc)."""
    c = conveyor
    lo, hi = c.domain()
    bin_size = c.bin_diameters * c.d_large

    def observe(state: SimState, params) -> dict:
        p = state.particles
        area = jnp.pi * p.radius**2
        index = measure.segregation_index(p.pos, 2 * p.radius, p.active, lo, hi, bin_size, weights=area)
        wl = jnp.where(p.active & (p.material == 0), area, 0.0)
        ws = jnp.where(p.active & (p.material == 1), area, 0.0)
        y = p.pos[:, 1]
        sep = (jnp.sum(wl * y) / jnp.sum(wl) - jnp.sum(ws * y) / jnp.sum(ws)) / c.depth
        vx = jnp.sum((wl + ws) * p.vel[:, 0]) / jnp.sum(wl + ws)
        return {"index": index, "separation": sep, "vx": vx, "y": y}

    return observe


def simulate(conveyor: Conveyor, particles: Particles, progress: bool = False, callback=None) -> dict:
    """Run the belt (host driver, capacities grown as needed). Returns {"t" (R,) [s],
    "distance" (R,) [m], the records of :func:`make_observe`, "config"}."""
    c = conveyor
    cfg = config_for(c, particles)
    res = run(particles, conveyor_params(c, particles.pos.dtype), cfg, c.n_steps, walls=belt_walls(c, dtype=particles.pos.dtype),
              observe=make_observe(c), record_every=c.record_every, grow=True, progress=progress, max_overlap=0.1,
              callback=callback)
    out = {k: np.asarray(v) for k, v in res.records.items()}
    out.update(t=np.asarray(res.times), distance=np.asarray(res.times) * c.belt_speed, config=res.config,
               final=res.state.particles)
    return out


def passage_period(t, heights) -> float:
    """[s] the period of the strongest oscillation of the particles' heights (R, N): the peak of
    their mean power spectrum, each height series detrended (a least-squares line removed)."""
    t, y = np.asarray(t, np.float64), np.asarray(heights, np.float64)
    A = np.stack([np.ones_like(t), t - t.mean()], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    power = np.mean(np.abs(np.fft.rfft(y - A @ coef, axis=0)) ** 2, axis=1)
    freq = np.fft.rfftfreq(len(t), t[1] - t[0])
    k = 1 + int(np.argmax(power[1:]))
    if 0 < k < len(power) - 1:  # a parabola through the peak and its neighbours
        a, b, cc = np.log(power[k - 1: k + 2])
        k = k + 0.5 * (a - cc) / (a - 2 * b + cc)
    return float(1.0 / (k * (freq[1] - freq[0])))


def layer_shares(conveyor: Conveyor, pos, radius, small, layer: float = 1 / 3):
    """The seed's two mechanisms from positions: (fines_top, large_bottom), the small discs'
    share of the area in the top ``layer`` of the bed (the fines percolating down empty it) and
    the large discs' share of the area in its bottom ``layer`` (the large ones rising empty it).
    The layers are taken by height above the belt under each disc (the catenary at its x, the
    slice periodic), by cumulative area from the top and from the bottom. pos (F, N, 2) [m]
    (or (N, 2)), radius (N,) [m], small (N,) bool. Mixed at random each is about its species'
    share of the whole bed; with the small ones all on the belt, both are 0. Returns two (F,)
    arrays (floats for one frame)."""
    pos = np.asarray(pos, np.float64)
    one = pos.ndim == 2
    pos = pos[None] if one else pos
    if not 0 < layer <= 0.5:
        raise ValueError(f"layer_shares: layer={layer} must be in (0, 0.5]")
    area = np.pi * np.asarray(radius, np.float64) ** 2
    small = np.asarray(small, bool)
    h = pos[..., 1] - conveyor.belt_height(np.mod(pos[..., 0], conveyor.idler_spacing))
    order = np.argsort(h, axis=1)  # bottom first
    a = area[order]
    s = small[order]
    below = np.cumsum(a, axis=1) - a  # area under each disc's place in the order
    above = area.sum() - below - a
    bottom = below < layer * area.sum()
    top = above < layer * area.sum()
    fines_top = (a * (top & s)).sum(1) / (a * top).sum(1)
    large_bottom = (a * (bottom & ~s)).sum(1) / (a * bottom).sum(1)
    return (float(fines_top[0]), float(large_bottom[0])) if one else (fines_top, large_bottom)


def detrended_spectrum(t, series, degree: int = 3):
    """(periods [s], power) of ``series`` (R,) at the records' times t (R,) [s], evenly spaced,
    after a least-squares polynomial of ``degree`` in t (the slow segregation) is removed;
    the zero frequency left out, longest period first."""
    t, y = np.asarray(t, np.float64), np.asarray(series, np.float64)
    y = y - np.polyval(np.polyfit(t - t.mean(), y, degree), t - t.mean())
    power = np.abs(np.fft.rfft(y)) ** 2
    freq = np.fft.rfftfreq(len(t), t[1] - t[0])
    return 1.0 / freq[1:], power[1:]


def fluctuation_periods(t, series, bands=((1.5, 20.0), (20.0, None)), degree: int = 3) -> list:
    """The strongest fluctuation of ``series`` (R,) in each band (lo, hi) of periods [s] (hi
    None: a third of the run) of its :func:`detrended_spectrum`: (period [s], prominence: its
    power over the band's median power), or None for a band the run cannot resolve. A band
    whose power only rises towards its long end (what is left of the trend) gives its longest
    period, with a prominence that says little."""
    periods, power = detrended_spectrum(t, series, degree)
    span = float(np.asarray(t)[-1] - np.asarray(t)[0])
    out = []
    for lo, hi in bands:
        hi = span / 3 if hi is None else hi
        sel = np.flatnonzero((periods >= lo) & (periods <= hi * (1 + 1e-9)))
        if sel.size < 3:
            out.append(None)
            continue
        k = sel[np.argmax(power[sel])]
        out.append((float(periods[k]), float(power[k] / np.median(power[sel]))))
    return out


CONVEYOR_FILE = (
    Key("belt", "belt_speed", "belt_speed", "speed", "m/s", "belt speed"),
    Key("belt", "idler_spacing", "idler_spacing", "length", "m", "distance between idlers (the periodic slice)"),
    Key("belt", "idler_diameter", "idler_diameter", "length", "cm", "idler diameter"),
    Key("belt", "sag", "sag", "length", "cm", "the belt's catenary sag between idlers"),
    Key("ore", "depth", "depth", "length", "cm", "settled depth of the ore"),
    Key("ore", "d_large", "d_large", "length", "mm", "diameter of the large particles"),
    Key("ore", "size_ratio", "size_ratio", "number", "", "D: large over small diameter"),
    Key("ore", "mass_ratio", "mass_ratio", "number", "", "M: mass of the large over the small ones, in all"),
    Key("ore", "density", "density", "density", "kg/m^3", "particle density"),
    Key("contact", "mu", "mu", "number", "", "friction (particles and belt)"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "duration", "duration", "time", "s", "belt time run (x belt speed = distance travelled)"),
    Key("run", "record_interval", "record_interval", "time", "ms", "time between records"),
    Key("run", "bin_diameters", "bin_diameters", "number", "", "segregation index bins, in large diameters"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "segments_per_span", "segments_per_span", "count", "", "wall segments of the belt per span"),
)
"""The settings file of ``dem-jax run conveyor`` (:mod:`dem_jax.scenarios.files`)."""
