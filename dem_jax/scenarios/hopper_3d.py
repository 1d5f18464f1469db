"""A slot hopper in 3-D: spheres drain through a slot, and the discharge rate against the slot
width (Beverloo's law for a slot).

The 2-D hopper's cross-section (:mod:`dem_jax.scenarios.hopper`: a vertical section ``width``
B wide over a convergent section whose walls lean ``half_angle`` from the vertical down to a
slot ``outlet`` D wide at z = 0; ``half_angle`` = 0 is a flat floor with a slot) is extruded
along y as triangles (:func:`dem_jax.walls.planes.extruded_triangles`) in a domain periodic
along y over ``depth``: a slice of a long slot, with no end walls. The spheres start on a
lattice in the vertical section, settle on a gate across the slot, and drain once the gate is
gone; what falls ``drop`` below the slot leaves the run (``SimConfig.outflow_z``).

Outcome: the mass discharged against time, per metre of slot, and its steady rate
(:func:`dem_jax.scenarios.hopper.steady_rate`); over several slot widths, the fit of
W = C rho_b sqrt(g) (D - k d)^(3/2) per metre of slot (:func:`~dem_jax.scenarios.hopper.beverloo_fit`,
the law a long slot follows in 3-D as in 2-D). Defaults: glass-like beads of 4-5 mm,
2500 kg/m^3, mu = 0.5, eps = 0.3, in a 10 cm hopper with 30 degree walls and a 3 cm slot, a
3 cm slice (about 4 000 spheres); kn [N/m] keeps the overlaps of the beads' impacts at the
slot's exit speeds near 1 % of a diameter.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate
from ..contact import ContactParams, collision_time, make_params
from ..particles.spheres import make_spheres
from ..simulate import run
from ..state import SimConfig, SimState, make_config
from ..walls.planes import extruded_triangles, join_planes
from .files import Key
from .hopper import SlotGeometry, check_slot_hopper, steady_rate
from .timing import RecordPlan

G = 9.81
STEADY_UPTO = 0.4  # the steady rate is fitted until this fraction of the bed has left (the head still high)


@dataclasses.dataclass(frozen=True)
class SlotHopper3D(SlotGeometry, RecordPlan):
    """The hopper slice, its beads and the run plan (SI units; defaults: the module doc)."""

    width: float = 0.1  # B
    outlet: float = 0.03  # D
    half_angle: float = 30.0  # [deg] of the convergent walls from the vertical
    depth: float = 0.03  # the periodic slice along the slot
    fill_height: float = 0.06  # settled bed above the transition (aimed at)
    d_min: float = 0.004
    d_max: float = 0.005
    density: float = 2500.0
    mu: float = 0.5
    mu_wall: float = 0.5
    eps: float = 0.3
    kn: float = 5e3
    steps_per_collision: int = 20
    duration: float = 0.6  # [s] of discharge
    record_interval: float = 0.005  # [s]
    drop: float = 0.02  # [m] below the slot, where beads leave the run
    bed_solid_fraction: float = 0.6  # assumed, to size the fill; the reached bed is measured
    settle_steps: int = 100_000

    def __post_init__(self):
        check_slot_hopper(self, ("width", "outlet", "depth", "fill_height", "d_min", "density", "kn", "duration",
                                 "record_interval", "drop"))
        if not 0.3 < self.bed_solid_fraction < 0.74:
            raise ValueError("SlotHopper3D: invalid bed_solid_fraction (in (0.3, 0.74))")
        if self.width < 4 * self.pitch:
            raise ValueError(f"SlotHopper3D: width={self.width} m holds fewer than 4 beads across; widen it")
        if self.outlet < 2 * self.pitch:
            raise ValueError(f"SlotHopper3D: outlet={self.outlet} m holds fewer than 2 lattice sites across "
                             f"(pitch {self.pitch:.4g} m); widen it")
        if self.depth < 3 * (self.d_max + self.skin):
            raise ValueError(f"SlotHopper3D: depth={self.depth} m is below 3 cells of the periodic slice "
                             f"(3 x (d_max + skin) = {3 * (self.d_max + self.skin):.4g} m); make the slice deeper")

    @classmethod
    def small(cls, **kw) -> "SlotHopper3D":
        """A quick case for tests: about 900 beads of 4-5 mm in a 5 cm hopper, a 2 cm slice."""
        base = dict(width=0.05, outlet=0.02, depth=0.02, fill_height=0.05, duration=0.3, settle_steps=60_000)
        base.update(kw)
        return cls(**base)

    # ---- geometry and timing -------------------------------------------------------------

    @property
    def pitch(self) -> float:
        """[m] the spacing of the fill's lattice."""
        return 1.05 * self.d_max

    @property
    def skin(self) -> float:
        return 0.4 * self.d_min

    @property
    def n_spheres(self) -> int:
        """Beads for a bed of ``fill_height`` above the transition at ``bed_solid_fraction``."""
        h = self.transition
        area = 0.5 * (self.outlet + self.width) * h + self.width * self.fill_height
        mean_volume = math.pi / 6 * self.d_mean**3 * (1 + (self.d_max - self.d_min) ** 2 / (4 * self.d_mean**2))
        return int(round(area * self.depth * self.bed_solid_fraction / mean_volume))

    @property
    def wall_top(self) -> float:
        """[m] the walls' top: a pitch above the fill's lattice."""
        return float(lattice_sites(self)[self.n_spheres - 1, 2]) + 1.5 * self.pitch

    @property
    def dt(self) -> float:
        """[s] ``steps_per_collision`` steps of the lightest pair's contact at eps = 1."""
        m = self.density * math.pi * self.d_min**3 / 6
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    def domain(self):
        reach = 0.5 * self.width + self.d_max
        return (-reach, 0.0, -self.drop - 2 * self.d_max), (reach, self.depth, self.wall_top + self.d_max)


def hopper_params(hopper: SlotHopper3D, mu=None, eps=None, dtype=None) -> ContactParams:
    """Contact parameters (bead-bead mu and eps, bead-wall mu_wall); gravity along -z. Values
    may be traced."""
    mu = hopper.mu if mu is None else mu
    eps = hopper.eps if eps is None else eps
    return make_params(kn=hopper.kn, mu=mu, eps=eps, mu_wall=hopper.mu_wall, eps_wall=eps, gravity=(0.0, 0.0, -G),
                       dtype=dtype)


def hopper_walls(hopper: SlotHopper3D, gate: bool = False, dtype=None):
    """The walls as triangles, a top size past the slice at each end: the left side (vertical,
    convergent) and the right (convergent, vertical); with ``gate`` a strip closes the slot."""
    B, D, h, top = 0.5 * hopper.width, 0.5 * hopper.outlet, hopper.transition, hopper.wall_top
    y0, y1 = -hopper.d_max, hopper.depth + hopper.d_max
    profile = [[(-B, top), (-B, h), (-D, 0.0)], [(D, 0.0), (B, h), (B, top)]] + ([[(-D, 0.0), (D, 0.0)]] if gate else [])
    return join_planes(*(extruded_triangles(line, y0, y1, dtype=dtype) for line in profile))


def lattice_sites(hopper: SlotHopper3D) -> np.ndarray:
    """(M, 3) [m] a cubic lattice of ``pitch`` inside the hopper above the gate, lowest layer
    first, with M >= n_spheres: each site's cell clear of the walls (and of the gate by a
    tenth of a pitch), the pitch kept across the periodic seam."""
    p = hopper.pitch
    along = (np.arange(int(hopper.depth // p)) + 0.5) * p
    sites, z = [], 0.6 * p
    while sum(len(s) for s in sites) < hopper.n_spheres:
        half = 0.5 * hopper.width_at(z - 0.5 * p) - 0.5 * p  # the cell's lower corners inside the walls
        across = int(np.floor(half / p + 0.5 + 1e-9)) * 2 if half > 0 else 0
        x = (np.arange(across) - 0.5 * (across - 1)) * p
        x = x[np.abs(x) <= half + 1e-12]
        xx, yy = np.meshgrid(x, along, indexing="ij")
        sites.append(np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, z)], axis=1))
        z += p
    return np.concatenate(sites)


def fill(hopper: SlotHopper3D, key, progress: bool = False, dtype=None):
    """The settled bed on the closed gate (not differentiated): ``n_spheres`` beads of diameters
    uniform in [d_min, d_max] on the lattice (the key decides the sizes and a jitter in the
    lattice cells), settled at rest. Returns the Spheres."""
    n = hopper.n_spheres
    k_d, k_jit = jax.random.split(key)
    d = np.asarray(jax.random.uniform(k_d, (n,), minval=hopper.d_min, maxval=hopper.d_max), np.float64)
    jitter = np.asarray(jax.random.uniform(k_jit, (n, 3), minval=-0.4, maxval=0.4), np.float64)
    pos = lattice_sites(hopper)[:n] + jitter * (hopper.pitch - d)[:, None]
    loose = make_spheres(pos, d / 2, density=hopper.density, dtype=dtype)
    lo, hi = hopper.domain()
    return generate.settle(loose, hopper_walls(hopper, gate=True, dtype=dtype), hopper_params(hopper, dtype=dtype), lo, hi,
                           dt=hopper.dt, max_steps=hopper.settle_steps, check_every=5_000, progress=progress,
                           periodic_y=True)


def bulk_density(hopper: SlotHopper3D, particles) -> float:
    """[kg/m^3] of the settled bed in the vertical section, between 10 % and 60 % of the fill
    height above the transition (bead centres counted)."""
    z = np.asarray(particles.pos, np.float64)[:, 2]
    m = np.asarray(particles.mass, np.float64)
    z0, z1 = hopper.transition + 0.1 * hopper.fill_height, hopper.transition + 0.6 * hopper.fill_height
    return float(m[(z > z0) & (z < z1)].sum() / (hopper.width * hopper.depth * (z1 - z0)))


def config_for(hopper: SlotHopper3D, particles) -> SimConfig:
    lo, hi = hopper.domain()
    return make_config(particles, hopper.dt, lo, hi, walls=hopper_walls(hopper, dtype=particles.pos.dtype),
                       skin=hopper.skin, max_neighbors=14, periodic_y=True, outflow_z=-hopper.drop)


def discharged_observe(state: SimState, params) -> dict:
    """{"left": the mass that has left the run [kg], "wall_force": (S, 3) [N] on each triangle}."""
    p = state.particles
    return {"left": jnp.sum(jnp.where(p.active, 0.0, p.mass)), "wall_force": state.wall_force}


def discharge(hopper: SlotHopper3D, particles, params=None, progress: bool = False) -> dict:
    """Drain the hopper from the settled bed ``particles`` (host driver, capacities grown as
    needed). Returns {"t" (R,) [s], "discharged" (R,) [kg/m] per metre of slot, "rate" [kg/s
    per m] (the steady rate, :func:`steady_rate`, from 0.1 s until ``STEADY_UPTO`` of the bed
    has left, or NaN if the run is too short for it),
    "total" [kg/m], "records", "state", "config"}."""
    params = hopper_params(hopper, dtype=particles.pos.dtype) if params is None else params
    cfg = config_for(hopper, particles)
    res = run(particles, params, cfg, hopper.n_steps, walls=hopper_walls(hopper, dtype=particles.pos.dtype),
              observe=discharged_observe, record_every=hopper.record_every, grow=True, progress=progress,
              max_overlap=0.15)
    t = np.asarray(res.times)
    q = np.asarray(res.records["left"], np.float64) / hopper.depth
    total = float(np.sum(np.asarray(particles.mass, np.float64))) / hopper.depth
    return {"t": t, "discharged": q, "rate": _steady(hopper, t, q, total), "total": total, "records": res.records,
            "state": res.state, "config": res.config}


def _steady(hopper: SlotHopper3D, t, q, total: float) -> float:
    """The steady rate of discharged(t) from 0.1 s until ``STEADY_UPTO`` of ``total`` has left
    (NaN when the run is too short for it)."""
    try:
        return steady_rate(t, q, total, start=min(0.1, 0.3 * hopper.duration), upto=STEADY_UPTO)
    except ValueError:
        return float("nan")


HOPPER_3D_FILE = (
    Key("hopper", "width", "width", "length", "m", "width of the vertical section"),
    Key("hopper", "outlet", "outlet", "length", "m", "slot width"),
    Key("hopper", "half_angle", "half_angle", "number", "", "convergent walls from the vertical [deg]"),
    Key("hopper", "depth", "depth", "length", "m", "the periodic slice along the slot"),
    Key("hopper", "drop", "drop", "length", "m", "below the slot, where beads leave the run"),
    Key("bed", "fill_height", "fill_height", "length", "m", "settled bed above the transition"),
    Key("bed", "d_min", "d_min", "length", "mm", "smallest bead diameter"),
    Key("bed", "d_max", "d_max", "length", "mm", "largest bead diameter (uniform in between)"),
    Key("bed", "density", "density", "density", "kg/m^3", "bead density"),
    Key("bed", "bed_solid_fraction", "bed_solid_fraction", "number", "", "assumed, to size the fill"),
    Key("contact", "mu", "mu", "number", "", "bead-bead friction"),
    Key("contact", "mu_wall", "mu_wall", "number", "", "bead-wall friction"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness"),
    Key("run", "duration", "duration", "time", "s", "discharge time"),
    Key("run", "record_interval", "record_interval", "time", "ms", "time between records"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "settle_steps", "settle_steps", "count", "", "steps the fill may take to come to rest"),
)
"""The settings file of ``dem-jax run hopper --dim 3`` (:mod:`dem_jax.scenarios.files`)."""


def outcomes(hopper: SlotHopper3D, start, records) -> dict:
    """The run's outcomes from its records (``left`` against ``time``): the ``steady_rate`` [kg/s
    per m of slot] (NaN when the run is too short for it), the ``discharged`` mass [kg/m], the
    settled bed's ``bulk_density`` [kg/m^3] and its ``n_spheres``."""
    t = np.asarray(records["time"], np.float64)
    q = np.asarray(records["left"], np.float64) / hopper.depth
    total = float(np.sum(np.asarray(start.particles.mass, np.float64))) / hopper.depth
    return {"steady_rate": _steady(hopper, t, q, total), "discharged": float(q[-1]), "bulk_density": bulk_density(hopper, start.particles),
            "n_spheres": int(start.particles.n)}
