"""Mass flow from a slot hopper (seed, section 11, Figs 23-24) and the discharge rate against
the outlet width (the 2-D Beverloo law).

A symmetric slot hopper: a vertical section ``width`` B wide above a convergent section whose
walls lean ``half_angle`` from the vertical down to a slot ``outlet`` D wide at y = 0 (the
walls become vertical at y = :attr:`SlotHopper.transition`). The bed is poured loosely onto a
gate across the slot and settled; the gate is then gone and the bed drains. What falls
``drop`` below the slot leaves the run (``SimConfig.outflow_y``).

Sample lines (seed: "in the opening, halfway up the convergent section, where the walls become
vertical and near the top", and one just below the opening) are horizontal lines across the
hopper at ``sample_heights``; below the slot a line spans the slot's width and a top size
either side. Measured through each
line, at every record:

- ``mass_above`` [kg/m]: the mass of the bed above the line (centres above it, still in the run);
- ``band_rate`` [kg/s per m]: the downward mass flux through the line estimated from the
  particles near it, sum m_i (-v_y,i) K(y_i - y_line) with K a Gaussian of width
  ``band`` top sizes (smooth in the parameters: a calibration target);
- ``band_speed`` [m/s]: the mass-weighted mean downward speed of those particles (0 where
  the band holds less than 5 % solid: the bed's surface has fallen below the line);
- ``wall_force`` (S, 2) [N/m]: the load on each wall segment (the dynamic wall loads).

The positions are recorded too: :func:`analyse` counts the mass whose centre crossed each
line between records (``measure.flow_through_line``), the exact hard measure, and checks
the mass balance: what crossed a line equals what left the bed above it.

Our 2-D reading (the seed gives only the shape, Fig. 23, and the results, Fig. 24; say it with
every result): masses are per metre of depth (disc area x density); discs of 2-3 cm, 2500
kg/m^3, mu = 0.5 against discs and walls, eps = 0.3; the hopper 1 m wide with a 0.2 m slot,
30 degree walls, 1 m of bed above the transition (2 334 discs). kn = 5e6 N/m per metre: the
largest overlaps of the settled bed stay under 15 % of the smaller radius (the run's
``max_overlap``); 20 steps per collision of the smallest pair, dt = 44 us.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate, measure
from ..contact import ContactParams, make_params
from ..particles import Particles
from ..simulate import run
from ..state import SimConfig, SimState, join_walls, make_config, make_walls
from ..walls import shapes
from .files import Key
from .timing import RecordPlan, disc_step

G = 9.81
SETTLED_FRACTION = 0.82  # the solid fraction of a settled 2-D bed of these discs (for sizing the fill)


class SlotGeometry:
    """The cross-section both slot hoppers share (2-D and the 3-D slice): ``width``, ``outlet``,
    ``half_angle`` and the bead sizes of a frozen dataclass (a mixin)."""

    @property
    def transition(self) -> float:
        """[m] the height where the walls become vertical."""
        return 0.5 * (self.width - self.outlet) / math.tan(math.radians(self.half_angle)) \
            if self.half_angle > 0 else 0.0

    @property
    def d_mean(self) -> float:
        return 0.5 * (self.d_min + self.d_max)

    def width_at(self, y: float) -> float:
        """[m] the inside width at height y >= 0 above the slot."""
        h = self.transition
        return self.width if y >= h or h == 0 else self.outlet + (self.width - self.outlet) * y / h


def check_slot_hopper(h, positive: tuple) -> None:
    """The door checks of a slot hopper's settings (2-D or 3-D): the fields ``positive`` > 0,
    sizes, angle, friction, restitution, a slot narrower than the hopper and wider than two top
    sizes, a drop of two top sizes. Raises ValueError naming the setting."""
    name = type(h).__name__
    bad = [k for k in positive if not getattr(h, k) > 0]
    if not h.d_max >= h.d_min:
        bad.append("d_max (>= d_min)")
    if not 0 <= h.half_angle < 80:
        bad.append("half_angle (in [0, 80) degrees from the vertical)")
    if not h.mu >= 0 or not h.mu_wall >= 0:
        bad.append("mu / mu_wall (>= 0)")
    if not 0 < h.eps <= 1:
        bad.append("eps (in (0, 1])")
    if bad:
        raise ValueError(f"{name}: invalid {', '.join(bad)}")
    if h.outlet >= h.width:
        raise ValueError(f"{name}: outlet={h.outlet} m must be narrower than width={h.width} m")
    if h.outlet <= 2 * h.d_max:
        raise ValueError(f"{name}: outlet={h.outlet} m jams at once: make it more than two top sizes "
                         f"(d_max={h.d_max} m; Beverloo's law holds above about 5)")
    if h.drop < 2 * h.d_max:
        raise ValueError(f"{name}: drop={h.drop} m must be at least two top sizes ({2 * h.d_max} m)")


@dataclasses.dataclass(frozen=True)
class SlotHopper(SlotGeometry, RecordPlan):
    """The hopper, its material and the run plan (SI units, masses per metre of depth;
    defaults: our reading of the seed's case, see the module doc)."""

    width: float = 1.0  # B
    outlet: float = 0.2  # D
    half_angle: float = 30.0  # [deg] of the convergent walls from the vertical
    fill_height: float = 1.0  # settled bed above the transition (aimed at, within a few %)
    d_min: float = 0.02
    d_max: float = 0.03
    density: float = 2500.0
    mu: float = 0.5
    eps: float = 0.3
    mu_wall: float = 0.5
    kn: float = 5e6
    steps_per_collision: int = 20
    duration: float = 6.0  # [s] of discharge
    record_interval: float = 0.005  # [s]
    drop: float = 0.3  # [m] below the slot, where particles leave the run
    sample_heights: Optional[tuple] = None  # [m]; None: the seed's four lines
    band: float = 1.0  # width of the sample lines' kernel, in top sizes
    loose_fraction: float = 0.38  # solid fraction of the poured (random) fill

    def __post_init__(self):
        check_slot_hopper(self, ("width", "outlet", "fill_height", "d_min", "density", "kn", "duration",
                                 "record_interval", "drop", "band"))
        if not 0 < self.loose_fraction < 0.55:
            raise ValueError("SlotHopper: invalid loose_fraction (in (0, 0.55): a random fill jams above)")
        lo, hi = -self.drop, self.wall_top
        outside = [h for h in self.heights if not lo < h < hi]
        if outside:
            raise ValueError(f"SlotHopper: sample_heights {outside} lie outside the domain: each must be between "
                             f"the outflow at y = {lo:.3f} m and the top of the walls at y = {hi:.3f} m")

    @classmethod
    def small(cls, **kw) -> "SlotHopper":
        """A small, quick case for tests: about 400 discs of 1-1.4 cm, a 7 cm slot."""
        base = dict(width=0.2, outlet=0.07, fill_height=0.2, d_min=0.010, d_max=0.014, kn=1.2e6, duration=1.0,
                    drop=0.08, record_interval=0.002)
        base.update(kw)
        return cls(**base)

    # ---- geometry and timing -------------------------------------------------------------

    @property
    def mean_area(self) -> float:
        return math.pi / 4 * self.d_mean**2 * (1 + (self.d_max - self.d_min) ** 2 / (12 * self.d_mean**2))

    def area_below(self, y: float) -> float:
        """[m^2] of the hopper's inside between the slot and height y >= 0."""
        h = self.transition
        if y <= h:
            return 0.5 * (self.outlet + self.width_at(y)) * y
        return 0.5 * (self.outlet + self.width) * h + self.width * (y - h)

    @property
    def n_discs(self) -> int:
        return int(round(self.area_below(self.transition + self.fill_height) * SETTLED_FRACTION / self.mean_area))

    @property
    def loose_top(self) -> float:
        """[m] the top of the poured fill: its area at ``loose_fraction`` holds the discs."""
        need = self.n_discs * self.mean_area / self.loose_fraction
        h = self.transition
        return h + max(0.0, need - self.area_below(h)) / self.width if need > self.area_below(h) else \
            _bisect(lambda y: self.area_below(y) - need, 0.0, h)

    @property
    def wall_top(self) -> float:
        return self.loose_top + 2 * self.d_max

    @property
    def heights(self) -> tuple:
        """[m] the sample lines' heights unless ``sample_heights`` is given: the seed's four
        (the slot, halfway up the convergent section, the transition, 80 % up the bed) and one
        half a slot width below the slot (the seed quotes the speed "just below the opening"; at
        most half way down to the outflow)."""
        if self.sample_heights is not None:
            return tuple(float(h) for h in self.sample_heights)
        h = self.transition
        return (0.0, 0.5 * h, h, h + 0.8 * self.fill_height, -0.5 * min(self.outlet, self.drop))

    def line(self, height: float) -> tuple:
        """((x0, y), (x1, y)) [m] the sample line at ``height``, left to right."""
        half = 0.5 * self.width_at(height) if height >= 0 else 0.5 * self.outlet + self.d_max
        return (-half, height), (half, height)

    @property
    def dt(self) -> float:
        return disc_step(self.kn, self.density, self.d_min, self.steps_per_collision)

    def domain(self):
        return (-0.5 * self.width - self.d_max, -self.drop - 2 * self.d_max), \
            (0.5 * self.width + self.d_max, self.wall_top + self.d_max)


def _bisect(f, a: float, b: float, iters: int = 60) -> float:
    for _ in range(iters):
        m = 0.5 * (a + b)
        a, b = (m, b) if f(m) < 0 else (a, m)
    return 0.5 * (a + b)


def hopper_params(hopper: SlotHopper, mu=None, eps=None, dtype=None) -> ContactParams:
    mu = hopper.mu if mu is None else mu
    eps = hopper.eps if eps is None else eps
    return make_params(kn=hopper.kn, mu=mu, eps=eps, mu_wall=hopper.mu_wall, eps_wall=eps, dtype=dtype)


def hopper_walls(hopper: SlotHopper, gate: bool = False, dtype=None):
    """The hopper's walls: segments 0-1 the left wall (vertical, convergent), 2-3 the right
    (convergent, vertical); with ``gate``, segment 4 closes the slot."""
    B, D, h, top = 0.5 * hopper.width, 0.5 * hopper.outlet, hopper.transition, hopper.wall_top
    left = shapes.polyline([(-B, top), (-B, h), (-D, 0.0)], dtype=dtype)
    right = shapes.polyline([(D, 0.0), (B, h), (B, top)], dtype=dtype)
    parts = [left, right] + ([make_walls([(-D, 0.0)], [(D, 0.0)], dtype=dtype)] if gate else [])
    return join_walls(*parts)


def fill(hopper: SlotHopper, key, progress: bool = False, dtype=None) -> Particles:
    """The settled bed on the closed gate (poured loosely, settled at rest; not differentiated)."""
    h, top = hopper.transition, hopper.loose_top
    B, D = 0.5 * hopper.width, 0.5 * hopper.outlet
    poly = [(-D, 0.0), (D, 0.0)] + ([(B, h)] if top > h else []) + [(0.5 * hopper.width_at(top), top),
                                                                    (-0.5 * hopper.width_at(top), top)]
    poly += [(-B, h)] if top > h else []
    sizes = generate.uniform(hopper.d_min, hopper.d_max) if hopper.d_max > hopper.d_min else generate.constant(hopper.d_min)
    loose = generate.fill_polygon(key, poly, [generate.Subgroup(sizes, density=hopper.density)], count=hopper.n_discs,
                                  dtype=dtype)
    lo, hi = hopper.domain()
    return generate.settle(loose, hopper_walls(hopper, gate=True, dtype=dtype), hopper_params(hopper, dtype=dtype),
                           lo, hi, dt=hopper.dt, check_every=4_000, progress=progress)


def config_for(hopper: SlotHopper, particles: Particles) -> SimConfig:
    lo, hi = hopper.domain()
    walls = hopper_walls(hopper, dtype=particles.pos.dtype)
    return make_config(particles, hopper.dt, lo, hi, walls=walls, max_neighbors=8,
                       max_wall_contacts=max(256, particles.n), outflow_y=-hopper.drop)


def make_observe(hopper: SlotHopper):
    """observe(state, params) -> {"pos" (N, 2), "mass_above" (L,), "band_rate" (L,),
    "band_speed" (L,), "wall_force" (S, 2)} for the lines at ``hopper.heights`` (module doc)."""
    lines = [hopper.line(y) for y in hopper.heights]
    y_line = np.array([a[1] for a, _ in lines])
    x_lo = np.array([a[0] for a, _ in lines])
    x_hi = np.array([b[0] for _, b in lines])
    sigma = hopper.band * hopper.d_max
    cover = 0.05 * hopper.density * (x_hi - x_lo)  # a band under 5 % solid counts as uncovered (speed 0)

    def observe(state: SimState, params) -> dict:
        p = state.particles
        dtype = p.pos.dtype
        x, y, m = p.pos[:, 0:1], p.pos[:, 1:2], jnp.where(p.active, p.mass, 0.0)[:, None]
        yl, xa, xb = (jnp.asarray(v, dtype)[None] for v in (y_line, x_lo, x_hi))
        above = jnp.sum(jnp.where(y > yl, m, 0.0), axis=0)
        kern = jnp.exp(-0.5 * ((y - yl) / sigma) ** 2) / (math.sqrt(2 * math.pi) * sigma)
        kern = kern * ((x > xa) & (x < xb))
        down = -p.vel[:, 1:2]
        rate = jnp.sum(m * down * kern, axis=0)
        weight = jnp.sum(m * kern, axis=0)  # [kg/m]: bulk density x line length where it is covered
        covered = weight > jnp.asarray(cover, dtype)
        speed = jnp.where(covered, rate / jnp.where(covered, weight, 1.0), 0.0)
        return {"pos": p.pos, "mass_above": above, "band_rate": rate, "band_speed": speed,
                "wall_force": state.wall_force}

    return observe


def simulate(hopper: SlotHopper, particles: Particles, params=None, progress: bool = False) -> dict:
    """Drain the hopper from the settled bed ``particles`` (host driver, capacities grown as
    needed). Returns {"t" (R,) [s], "records": observe's arrays, "mass" (N,), "config"}."""
    params = hopper_params(hopper, dtype=particles.pos.dtype) if params is None else params
    cfg = config_for(hopper, particles)
    res = run(particles, params, cfg, hopper.n_steps, walls=hopper_walls(hopper, dtype=particles.pos.dtype),
              observe=make_observe(hopper), record_every=hopper.record_every, grow=True, progress=progress,
              max_overlap=0.15)
    rec = {k: np.asarray(v) for k, v in res.records.items()}
    return {"t": np.asarray(res.times), "records": rec, "mass": np.asarray(particles.mass),
            "pos0": np.asarray(particles.pos), "config": res.config}


def analyse(hopper: SlotHopper, out: dict, window: float = 0.1) -> dict:
    """Flow rates through the sample lines from a :func:`simulate` result.

    Returns (L lines, W windows of ``window`` seconds):
      "t" (W,) [s] window centres; "crossing_rate" (W, L) [kg/s per m] the mass whose centre
      crossed each line downwards (net) per second; "band_rate" and "band_speed" (W, L) the
      window means of the kernel estimates (a last part window is left out); "crossed" (L,)
      [kg/m] the net mass that crossed each line over the run; "band_mass" (L,) [kg/m] the
      kernel estimate of it (band_rate integrated over the run); "lost_above" (L,) [kg/m] the
      drop in mass above it over the run (equal to "crossed" within the crossings
      :func:`measure.flow_through_line` sees: the mass balance); "discharged" (R,) [kg/m] the mass that has left the hopper through the
      slot at each record; "bulk_density" [kg/m^3] of the settled bed above the transition.
    """
    t, rec, mass = out["t"], out["records"], jnp.asarray(out["mass"])
    pos = np.concatenate([out["pos0"][None], rec["pos"]], axis=0)
    active = np.ones(mass.shape[0], bool)  # parked particles lie below every line: no false crossings
    lines = [hopper.line(y) for y in hopper.heights]
    step = jax.jit(jax.vmap(lambda p0, p1, a, b: measure.flow_through_line(p0, p1, mass, jnp.asarray(active), a, b),
                            in_axes=(0, 0, None, None)))
    flux = np.stack([np.asarray(step(jnp.asarray(pos[:-1]), jnp.asarray(pos[1:]), jnp.asarray(a), jnp.asarray(b)))
                     for a, b in lines], axis=1)  # (R, L) [kg/m] per record: left of a -> b is above, so downwards > 0
    m0 = np.asarray(out["mass"])
    above0 = np.array([m0[out["pos0"][:, 1] > y].sum() for y in hopper.heights])
    dt_rec = float(t[1] - t[0]) if len(t) > 1 else float(t[0])
    per = max(1, int(round(window / dt_rec)))
    n_w = len(t) // per
    win = lambda a: a[: n_w * per].reshape(n_w, per, *a.shape[1:])  # noqa: E731
    h, B = hopper.transition, hopper.width
    y0, y1 = h + 0.1 * hopper.fill_height, h + 0.6 * hopper.fill_height
    in_band = (out["pos0"][:, 1] > y0) & (out["pos0"][:, 1] < y1)
    return {
        "t": win(t).mean(axis=1),
        "crossing_rate": win(flux).sum(axis=1) / (per * dt_rec),
        "band_rate": win(rec["band_rate"]).mean(axis=1),
        "band_speed": win(rec["band_speed"]).mean(axis=1),
        "crossed": flux.sum(axis=0),
        "band_mass": rec["band_rate"].sum(axis=0) * dt_rec,
        "lost_above": above0 - rec["mass_above"][-1],
        "discharged": m0.sum() - (rec["pos"][:, :, 1] > 0) @ m0,
        "bulk_density": float(m0[in_band].sum() / (B * (y1 - y0))),
    }


def steady_rate(t, discharged, total: float, start: float = 0.3, upto: float = 0.6) -> float:
    """[kg/s per m] the discharge rate after the first ``start`` seconds and until ``upto`` of
    the ``total`` mass has left: the slope of a straight line fitted to discharged(t) there
    (the seed's rate falls only slowly with the head, so this is the rate Beverloo's law
    describes)."""
    t, q = np.asarray(t), np.asarray(discharged)
    sel = (t >= start) & (q <= upto * total)
    if sel.sum() < 3:
        raise ValueError(f"steady_rate: fewer than 3 records after t = {start} s before {upto} of the bed has "
                         f"left; run longer (duration) or start earlier")
    return float(np.polyfit(t[sel], q[sel], 1)[0])


def beverloo_rate(outlet, C: float, k: float, d: float, bulk_density: float):
    """[kg/s per m of slot] Beverloo's law for a slot, C rho_b sqrt(g) (D - k d)^(3/2), at slot
    widths ``outlet`` D [m] (0 where D <= k d)."""
    return C * bulk_density * math.sqrt(G) * np.clip(np.asarray(outlet, np.float64) - k * d, 0.0, None) ** 1.5


def beverloo_figure(outlet, rate, rate_sem, fit: dict, d: float, bulk_density: float, title: str):
    """The discharge rates (with their standard errors) against the slot width and the fitted
    law (``fit``: C and k of :func:`beverloo_fit`); a matplotlib figure."""
    from .. import plot

    D = np.asarray(outlet, np.float64)
    fig = plot.plot_curves(D, {"simulated": (np.asarray(rate), rate_sem, "o")}, xlabel="slot width D [m]",
                           ylabel="discharge rate [kg/s per m of slot]",
                           title=f"{title}: C = {fit['C']:.2f}, k = {fit['k']:.2f}")
    grid = np.linspace(D.min() * 0.9, D.max() * 1.05, 100)
    fig.axes[0].plot(grid, beverloo_rate(grid, fit["C"], fit["k"], d, bulk_density), "k-", lw=1, label="fit")
    fig.axes[0].legend(fontsize=7)
    return fig


def beverloo_fit(outlet, rate, d: float, bulk_density: float):
    """Fit the 2-D Beverloo law W = C rho_b sqrt(g) (D - k d)^(3/2) to discharge rates.

    outlet: (n,) slot widths D [m]; rate: (n,) [kg/s per m]; d: the particle diameter [m];
    bulk_density [kg/m^3]. Returns {"C", "k", "residuals" (n,) [kg/s per m]} (least squares
    in W; scipy, off the gradient path)."""
    from scipy.optimize import curve_fit

    D, W = np.asarray(outlet, np.float64), np.asarray(rate, np.float64)
    if D.shape != W.shape or D.size < 3:
        raise ValueError(f"beverloo_fit: needs at least 3 (outlet, rate) pairs of equal length; got {D.size}, {W.size}")
    def law(D, C, k):
        return beverloo_rate(D, C, k, d, bulk_density)

    (C, k), _ = curve_fit(law, D, W, p0=(1.0, 1.5), bounds=([0.0, 0.0], [10.0, 0.99 * D.min() / d]))
    return {"C": float(C), "k": float(k), "residuals": W - law(D, C, k)}


HOPPER_FILE = (
    Key("hopper", "width", "width", "length", "m", "width of the vertical section"),
    Key("hopper", "outlet", "outlet", "length", "m", "slot width"),
    Key("hopper", "half_angle", "half_angle", "number", "", "convergent walls from the vertical [deg]"),
    Key("hopper", "drop", "drop", "length", "m", "below the slot, where particles leave the run"),
    Key("bed", "fill_height", "fill_height", "length", "m", "settled bed above the transition"),
    Key("bed", "d_min", "d_min", "length", "mm", "smallest disc diameter"),
    Key("bed", "d_max", "d_max", "length", "mm", "largest disc diameter (uniform in between)"),
    Key("bed", "density", "density", "density", "kg/m^3", "disc density"),
    Key("bed", "loose_fraction", "loose_fraction", "number", "", "solid fraction of the poured fill"),
    Key("contact", "mu", "mu", "number", "", "disc-disc friction"),
    Key("contact", "mu_wall", "mu_wall", "number", "", "disc-wall friction"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "duration", "duration", "time", "s", "discharge time"),
    Key("run", "record_interval", "record_interval", "time", "ms", "time between records"),
    Key("run", "sample_heights", "sample_heights", "length", "m", "heights of the sample lines (left out: the "
        "seed's four and one below the slot)", optional=True, many=True),
    Key("run", "band", "band", "number", "", "width of the sample lines' kernel, in top sizes"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
)
"""The settings file of ``dem-jax run hopper`` (:mod:`dem_jax.scenarios.files`)."""
