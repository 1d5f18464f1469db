"""Mixing in a rotating tumbler (seed, section 10, Figures 21-22).

A drum (a circle of arcs) turning counter-clockwise about its centre, filled to ``fill`` of
its diameter with discs of one size distribution, coloured by the side of the vertical
mid-line they settled on. The two colours exchange sides with a period T while they mix, so
the horizontal centroid of one colour (over R) is a decaying sinusoid

    x_c(t) = c0 + A exp(-gamma t) cos(2 pi t / T + phi),   t in revolutions   (seed, sec. 10)

and gamma (the mixing rate) and T (the exchange period) are the outcomes (we fit the
difference of the two colours' centroids, which is the same sinusoid without the shift of the
whole bed towards the rising side); the mixing index
(dem_jax.measure.mixing_index) is recorded beside them.

The seed's case: a 30 cm drum at 6 rpm, fill 0.2, discs of 1.8 mm +- 2.4 %, giving
gamma = 0.7 and T = 0.61 per revolution (T ~ 0.25 for rigid rotation; the seed does not give
mu and eps). Scalings (say them with every result):
- ``Tumbler.scaled()``: a 10 cm drum of the same discs (a ninth of the discs) turning at
  the same Froude number omega^2 R / g as the seed's, 6 sqrt(3) = 10.4 rpm.
- Stiffness kn = 2e4 N/m per metre (overlaps ~2 % of d at the bottom of the bed); 20 steps
  per collision at eps = 1 (so every eps of a sensitivity study shares one dt).

Shape: ``aspect`` and ``sharpness`` make the particles super-ellipses (seed eq. 1) whose major
axis is the drawn size, in random orientations; the seed's section 10 attributes the gap between
its circles and the measured salt cubes to shape. The drum's arcs meet a super-ellipse along the
radial normal, whose overlap error is of order s^2 / R (dem_jax.particles.superellipse).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate, measure
from ..contact import ContactParams, collision_time, make_params, with_mu_eps
from ..measure import fits
from ..particles import superellipse
from ..simulate import rollout, run
from ..state import SimConfig, SimState, make_config
from ..walls import shapes
from ..walls.bodies import make_bodies
from .files import Key


@dataclasses.dataclass(frozen=True)
class Tumbler:
    """The drum, its fill and the run plan (SI units); defaults: the seed's full case."""

    diameter: float = 0.3
    rpm: float = 6.0
    fill: float = 0.2  # bed height / diameter
    d_mean: float = 1.8e-3
    d_spread: float = 0.024  # +- fraction of d_mean (uniform)
    density: float = 2500.0
    bed_solid_fraction: float = 0.82
    mu: float = 0.75
    eps: float = 0.5
    kn: float = 2e4
    steps_per_collision: int = 20
    arcs: int = 16
    revolutions: float = 3.0
    ramp_revolutions: float = 0.02
    records_per_revolution: int = 100
    settle_steps: int = 100_000
    aspect: float = 1.0
    sharpness: float = 2.0

    def __post_init__(self):
        superellipse.check_ranges(self.d_mean / 2, self.aspect, self.sharpness)
        bad = [k for k in ("diameter", "rpm", "d_mean", "density", "kn", "revolutions") if not getattr(self, k) > 0]
        if not 0 < self.fill < 0.9:
            bad.append("fill")
        if not 0 <= self.d_spread < 1:
            bad.append("d_spread")
        if self.d_mean * 10 > self.fill * self.diameter:
            bad.append("d_mean (the bed must be at least 10 discs deep)")
        if bad:
            raise ValueError(f"Tumbler: invalid {', '.join(bad)}")

    @classmethod
    def scaled(cls, diameter: float = 0.1, **kw) -> "Tumbler":
        """A smaller drum of the same discs at the seed's Froude number (see module doc)."""
        rpm = 6.0 * math.sqrt(0.3 / diameter)
        return cls(diameter=diameter, rpm=rpm, **kw)

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def omega(self) -> float:
        return self.rpm * 2 * math.pi / 60

    @property
    def area_ratio(self) -> float:
        """A particle's area over that of the disc of its major axis (1 for discs)."""
        return superellipse.area_ratio(self.aspect, self.sharpness)

    @property
    def dt(self) -> float:
        d_min = self.d_mean * (1 - self.d_spread)
        m = self.density * math.pi * (d_min / 2) ** 2 * self.area_ratio
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    @property
    def record_every(self) -> int:
        steps_per_rev = 2 * math.pi / self.omega / self.dt
        return max(1, int(round(steps_per_rev / self.records_per_revolution)))

    @property
    def n_steps(self) -> int:
        rev = self.record_every * self.records_per_revolution
        return int(round(self.revolutions * rev / self.record_every)) * self.record_every

    @property
    def n_discs(self) -> int:
        R, h = self.radius, self.fill * self.diameter
        theta = 2 * math.acos(1 - h / R)
        area = 0.5 * R * R * (theta - math.sin(theta))
        mean_area = math.pi / 4 * self.d_mean**2 * (1 + self.d_spread**2 / 3) * self.area_ratio
        return int(round(area * self.bed_solid_fraction / mean_area))


def tumbler_params(tumbler: Tumbler, mu=None, eps=None, dtype=None) -> ContactParams:
    mu = tumbler.mu if mu is None else mu
    eps = tumbler.eps if eps is None else eps
    # two materials (the colours) with the same properties
    return make_params(kn=tumbler.kn, mu=mu, eps=eps, mu_wall=mu, eps_wall=eps, n_materials=2, dtype=dtype)


def _shell(tumbler: Tumbler):
    return shapes.circle((0.0, 0.0), tumbler.radius, n=tumbler.arcs, body=0)


def _box(tumbler: Tumbler):
    reach = 1.02 * tumbler.radius
    return (-reach, -reach), (reach, reach)


def prepare(tumbler: Tumbler, key, progress: bool = False):
    """A settled, coloured bed (not differentiated): the discs are poured loosely into the
    lower part of the drum, settled at rest, and material 1 given to those left of x = 0.

    Returns (particles, config)."""
    R = tumbler.radius
    y_top = -R + min(1.9 * tumbler.radius, 2.2 * tumbler.fill * tumbler.diameter)
    t = np.linspace(0, 2 * np.pi, 129)[:-1]
    circle = 0.98 * R * np.stack([np.cos(t), np.sin(t)], axis=1)
    poly = circle[circle[:, 1] < y_top]
    half = math.sqrt(max(0.0, (0.98 * R) ** 2 - y_top**2))
    poly = np.concatenate([poly, [[half, y_top], [-half, y_top]]])
    poly = poly[np.argsort(np.arctan2(poly[:, 1], poly[:, 0]))]
    sizes = generate.uniform(tumbler.d_mean * (1 - tumbler.d_spread), tumbler.d_mean * (1 + tumbler.d_spread)) \
        if tumbler.d_spread > 0 else generate.constant(tumbler.d_mean)
    group = generate.Subgroup(sizes, density=tumbler.density, aspect=tumbler.aspect, sharpness=tumbler.sharpness)
    loose = generate.fill_polygon(key, poly, [group], count=tumbler.n_discs)
    walls = _shell(tumbler)
    lo, hi = _box(tumbler)
    bed = generate.settle(loose, walls, tumbler_params(tumbler), lo, hi, dt=tumbler.dt, max_steps=tumbler.settle_steps,
                          check_every=5_000, progress=progress, bodies=make_bodies([[0.0, 0.0]]))
    bed = bed.replace(material=jnp.where(bed.pos[:, 0] < 0, 1, 0).astype(jnp.int32))
    cfg = make_config(bed, tumbler.dt, lo, hi, walls=walls, max_neighbors=8)
    return bed, cfg


def tumbler_bodies(tumbler: Tumbler, dtype=None):
    ramp = tumbler.ramp_revolutions * 2 * math.pi / tumbler.omega
    return make_bodies([[0.0, 0.0]], omega=[tumbler.omega], ramp_time=[ramp], dtype=dtype)


def make_observe(tumbler: Tumbler, smooth_bins: float = 4.0):
    """observe(state, params) -> {"centroid": (x of material 1 - x of material 0) / R (the
    difference removes the whole bed's shift up the rising side), "mixing": smooth index}."""
    lo, hi = _box(tumbler)
    bin_size = smooth_bins * tumbler.d_mean

    def observe(state: SimState, params) -> dict:
        p = state.particles
        x = (measure.centroid(state, p.material == 1)[0] - measure.centroid(state, p.material == 0)[0]) / tumbler.radius
        mix = measure.mixing_index(p.pos, p.material, p.active, lo, hi, bin_size, smooth=0.5 * bin_size)
        return {"centroid": x, "mixing": mix}

    return observe


def times(tumbler: Tumbler) -> np.ndarray:
    """(records,) record times in revolutions."""
    n = tumbler.n_steps // tumbler.record_every
    return (np.arange(n) + 1) * tumbler.record_every * tumbler.dt * tumbler.omega / (2 * math.pi)


def simulate(tumbler: Tumbler, particles, cfg: SimConfig, params=None, progress: bool = False) -> dict:
    """Run the tumbler (host driver, checks); returns the records and the plain fit."""
    params = tumbler_params(tumbler) if params is None else params
    res = run(particles, params, cfg, tumbler.n_steps, walls=_shell(tumbler), bodies=tumbler_bodies(tumbler),
              observe=make_observe(tumbler), record_every=tumbler.record_every, grow=True, progress=progress,
              max_overlap=0.2)
    rec = {k: np.asarray(v) for k, v in res.records.items()}
    t = times(tumbler)
    fit = fits.fit_decaying_sinusoid(t, rec["centroid"], steps=60)
    return {"t": t, "records": rec, "fit": {k: float(v) for k, v in fit.items()}, "config": res.config}


def outcome_jacobian(tumbler: Tumbler, particles, cfg: SimConfig, gradient_memory=None, steps: int = 30, start=None):
    """gamma and T and their forward-mode derivatives with respect to (mu, eps) (particle and
    wall tied): the run's centroid records through the fixed-step fit.

    Returns ({"gamma", "period"}, {"gamma": (d/dmu, d/deps), "period": (...)}). The fit's start
    is taken from a plain run (pass ``start`` to reuse one). gradient_memory [steps]: see
    dem_jax.simulate.rollout.
    """
    from ..simulate import init_state

    walls = _shell(tumbler)
    params = tumbler_params(tumbler, dtype=particles.pos.dtype)
    state = init_state(particles, walls, params, cfg, tumbler_bodies(tumbler, particles.pos.dtype))
    observe = make_observe(tumbler)
    t = jnp.asarray(times(tumbler), particles.pos.dtype)
    if start is None:
        start = fits.initial_guess(np.asarray(t), simulate(tumbler, particles, cfg, params)["records"]["centroid"])

    def outcome(theta):
        fin, rec = rollout(state, with_mu_eps(params, theta[0], theta[1]), cfg, tumbler.n_steps, observe=observe,
                           record_every=tumbler.record_every, gradient_memory=gradient_memory)
        fit = fits.fit_decaying_sinusoid(t, rec["centroid"], steps=steps, start=start)
        out = jnp.stack([fit["gamma"], fit["period"]])
        return out, (out, fin.diag.flags)

    theta = jnp.asarray([tumbler.mu, tumbler.eps], particles.pos.dtype)
    jac, (value, flags) = jax.jit(jax.jacfwd(outcome, has_aux=True))(theta)
    if int(flags):
        from ..errors import ErrorCode

        raise ValueError(f"outcome_jacobian: the run set {ErrorCode(int(flags))!r}; use the config returned by simulate")
    jac = np.asarray(jac)
    return ({"gamma": float(value[0]), "period": float(value[1])},
            {"gamma": tuple(jac[0]), "period": tuple(jac[1])})


TUMBLER_FILE = (
    Key("drum", "diameter", "diameter", "length", "m", "drum diameter"),
    Key("drum", "rpm", "rpm", "number", "", "rotation rate [rpm]"),
    Key("drum", "arcs", "arcs", "count", "", "arcs that make the drum's wall"),
    Key("bed", "fill", "fill", "number", "", "bed height over the drum diameter"),
    Key("bed", "d_mean", "d_mean", "length", "mm", "mean disc diameter"),
    Key("bed", "d_spread", "d_spread", "number", "", "+- fraction of d_mean (uniform sizes)"),
    Key("bed", "density", "density", "density", "kg/m^3", "disc density"),
    Key("bed", "aspect", "aspect", "number", "", "super-ellipse aspect ratio A in [0.1, 1] (1 and sharpness 2: discs)"),
    Key("bed", "sharpness", "sharpness", "number", "", "super-ellipse sharpness n in [2, 20]"),
    Key("contact", "mu", "mu", "number", "", "friction (discs and wall)"),
    Key("contact", "eps", "eps", "number", "", "restitution (discs and wall)"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "revolutions", "revolutions", "number", "", "revolutions run"),
    Key("run", "records_per_revolution", "records_per_revolution", "count", "", "records per revolution"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "settle_steps", "settle_steps", "count", "", "most steps to settle the bed"),
)
"""The settings file of ``dem-jax run tumbler`` (:mod:`dem_jax.scenarios.files`)."""
