"""A numerical Jenike-Johansen style wall-friction shear tester (seed, section 12, Fig. 25).

Geometry (2-D, x along the shear, y up; lengths in m):

    lid (body 1: moves with the chamber in x, force-controlled in -y, load schedule N_k)
   |=================|
   |  o O o  O o o O |   chamber side walls (body 0), x = 0 and x = width,
   | O o O o  o O o  |   moved at the constant shear speed along +x,
   |_o__O__o__O_o__O_|   reaching down to the plate (``gap`` 0)
  ===================== plate (fixed, wall material 1)

The chamber and lid slide along the fixed plate at ``shear_speed``; the normal force on
the lid starts at ``loads[0]`` and steps down (seed: 400, 300, 200, 100 N). The shear force
is what it takes to keep the chamber and lid moving: minus the x-force the particles exert
on them. The effective wall-particle friction of load state k is

    nu_k = < F_shear >_k / N_k                                  (seed, section 12)

averaged over the settled part of the state (the last ``settle_fraction`` of it).

Units and scalings (say them with every result):
- 2-D discs are cylinders of length ``depth`` (default 40 mm, a square 40 x 40 mm cell):
  masses in kg, forces in N, kn in N/m for the whole cylinder contact, so the loads are the
  seed's 400 ... 100 N and the normal stress is N / (width * depth).
- Shear speed: the seed shears at 0.1 mm/s; we shear at ``shear_speed`` (default 0.2 m/s),
  which is still quasi-static: the inertial number I = (V / H) d_mean sqrt(rho / sigma)
  stays below 1e-2 (see :func:`inertial_numbers`); in a quasi-static test nu does not
  depend on the rate, and the run is 2000 times shorter.
- Stiffness: kn = 1e6 N/m gives overlaps of about 1 % of d at 400 N (an overlap
  check is in :func:`describe`); steps per collision 20 (the design's lower bound).
- Each load state shears the sample by ``stage_shear`` (default 0.8 mm, under one mean
  diameter): at 400 N the shear force reaches its plateau after about 0.6 mm.
- Neighbour lists are rebuilt every 20 steps (fixed schedule): unloading releases elastic
  energy that sends light discs off at up to 3 m/s (more at mu = 1), and the skin
  (0.3 d_min = 0.225 mm) allows 7 m/s.
- Preparation (not differentiated, like the choice of the particle set): discs are
  poured into a tall chamber by random sequential addition and compressed by the lid under
  loads[0] with the chamber at rest at ``prep_mu`` friction; "no consolidation is done
  before the measurements are taken" (seed).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax.numpy as jnp
import numpy as np

from .. import generate
from ..contact import ContactParams, RollingParams, collision_time, make_params
from ..ensemble import stack
from ..errors import CAPACITY_FIELDS
from ..particles import superellipse
from ..simulate import rollout, run
from ..state import SimConfig, SimState, join_walls, make_config, make_walls
from ..walls.bodies import make_bodies
from .files import Key, read_settings, settings_text

PLATE, CHAMBER = 1, 0  # wall materials: chamber walls and lid 0, plate 1


LOAD_OVER_WEIGHT = 10.0  # the smallest load, in sample weights
MAX_LOAD_OVERLAP = 0.1  # the largest mean contact overlap under a load, as a fraction of d_min


class LoadStages:
    """The load-state protocol of the 2-D tester and the 3-D cell: the stage lengths in steps
    and the check of the loads against the range the geometry measures (``load_range``)."""

    @property
    def steps_per_stage(self) -> int:
        """Steps per load state, rounded up to whole rebuild blocks and records."""
        unit = math.lcm(self.rebuild_every, self.record_every)
        return unit * max(1, math.ceil(self.stage_shear / self.shear_speed / self.dt / unit))

    @property
    def n_steps(self) -> int:
        return self.steps_per_stage * len(self.loads)

    def _check_loads(self, what: str) -> None:
        if self.rebuild_every % self.record_every and self.record_every % self.rebuild_every:
            raise ValueError(f"{type(self).__name__}: record_every must divide rebuild_every or be a multiple of it")
        lo, hi = self.load_range
        for load in self.loads:
            if load < lo or load > hi:
                why = (f"below {LOAD_OVER_WEIGHT:g} sample weights, gravity and not the load would set nu" if load < lo
                       else f"its mean contact overlap would exceed {MAX_LOAD_OVERLAP:g} d_min, beyond the linear law")
                raise ValueError(f"{type(self).__name__}: load {load:g} N is outside the {lo:.3g} - {hi:.3g} N this "
                                 f"{what} measures ({why}); check the unit of the loads (N, not kN), or change kn, "
                                 "width or n_particles")


@dataclasses.dataclass(frozen=True)
class ShearTester(LoadStages):
    """The tester's geometry and protocol (static: changing it recompiles).

    width [m] chamber width; d_min, d_max [m] disc diameters (uniform); n_particles;
    depth [m] out-of-plane length of the discs; density [kg/m^3];
    loads [N] the normal force of each load state, in order; shear_speed [m/s];
    stage_shear [m] chamber travel per load state; settle_fraction: the last part of each
    state averaged for nu; kn [N/m]; eps restitution used in preparation;
    steps_per_collision; rebuild_every [steps] (fixed schedule, vmap-friendly);
    record_every [steps] sampling of the force trace; prep_mu: friction during preparation;
    prep_time [s] compression time; lid_mass [kg]; gap [m] between the side walls and the
    plate (default 0: with a 0.2 mm gap, a disc pressed into the plate at mu = 1.03 was wedged
    under the end of the moving wall and shot out at 56 m/s);
    skin: neighbour skin as a fraction of d_min.
    mu_r: rolling friction (particle pairs and walls alike), or None (default): the linear
      contact model without rolling resistance; a number selects "linear-rolling".
    aspect, sharpness: the particles' shape, super-ellipses of A in [0.1, 1] and n in [2, 20]
      with major axes uniform in d_min..d_max, in random orientations (default 1, 2: discs).
      A non-round shape costs tens of times the run time of discs (docs/particle-shapes.md).
    """

    width: float = 0.040
    d_min: float = 0.75e-3
    d_max: float = 1.5e-3
    n_particles: int = 280
    depth: float = 0.040
    density: float = 2500.0
    loads: tuple = (400.0, 300.0, 200.0, 100.0)
    shear_speed: float = 0.2
    stage_shear: float = 0.8e-3
    settle_fraction: float = 0.5
    kn: float = 1e6
    eps: float = 0.5
    steps_per_collision: int = 20
    rebuild_every: int = 20
    record_every: int = 10
    prep_mu: float = 0.3
    prep_time: float = 0.02
    lid_mass: float = 0.01
    gap: float = 0.0
    skin: float = 0.3
    mu_r: Optional[float] = None
    aspect: float = 1.0
    sharpness: float = 2.0

    def __post_init__(self):
        checks = {
            "width": self.width > 0, "d_min": 0 < self.d_min <= self.d_max, "n_particles": self.n_particles >= 10,
            "depth": self.depth > 0, "density": self.density > 0, "shear_speed": self.shear_speed > 0,
            "stage_shear": self.stage_shear > 0, "settle_fraction": 0 < self.settle_fraction <= 1,
            "kn": self.kn > 0, "eps": 0 < self.eps <= 1, "steps_per_collision": self.steps_per_collision >= 10,
            "rebuild_every": self.rebuild_every >= 1, "record_every": self.record_every >= 1,
            "prep_mu": self.prep_mu >= 0, "mu_r": self.mu_r is None or self.mu_r >= 0, "prep_time": self.prep_time > 0, "lid_mass": self.lid_mass > 0,
            "gap": 0 <= self.gap < self.d_min / 2, "skin": 0 < self.skin <= 1,
            "loads": len(self.loads) >= 1 and all(v > 0 for v in self.loads),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"ShearTester: invalid {', '.join(f'{k}={getattr(self, k)!r}' for k in bad)}")
        superellipse.check_ranges(self.d_min / 2, self.aspect, self.sharpness)
        self._check_loads("tester")

    dim = 2

    @property
    def round(self) -> bool:
        return self.aspect == 1.0 and self.sharpness == 2.0

    @property
    def mean_disc_area(self) -> float:
        """[m^2] mean area of discs with diameters uniform in d_min .. d_max."""
        return np.pi / 4 * (self.d_min**2 + self.d_min * self.d_max + self.d_max**2) / 3

    @property
    def sample_weight(self) -> float:
        """[N] the weight of the sample (disc areas of the mean diameter^2, times the shape's area ratio)."""
        mean_area = self.mean_disc_area
        if not self.round:
            mean_area *= superellipse.area_ratio(self.aspect, self.sharpness)
        return self.n_particles * mean_area * self.depth * self.density * 9.81

    @property
    def load_range(self) -> tuple[float, float]:
        """[N] the loads the tester measures: at least LOAD_OVER_WEIGHT times the sample weight,
        and at most the load whose mean contact overlap (the load shared by the columns of
        particles across the width, over kn) is MAX_LOAD_OVERLAP of d_min."""
        columns = self.width / (0.5 * (self.d_min + self.d_max))
        return LOAD_OVER_WEIGHT * self.sample_weight, MAX_LOAD_OVERLAP * columns * self.kn * self.d_min

    @property
    def fill_height(self) -> float:
        """[m] height of the poured (loose: bounding circles at area fraction 0.4) sample."""
        mean_area = self.mean_disc_area
        bound = float(superellipse.bounding_radius(1.0, self.aspect, self.sharpness))
        return self.n_particles * mean_area * bound**2 / (0.4 * self.width)

    @property
    def dt(self) -> float:
        r = self.d_min / 2
        area = np.pi * r**2 if self.round else float(superellipse.area_and_polar_moment(r, self.aspect * r, self.sharpness)[0])
        m_min = self.density * area * self.depth
        return float(collision_time(self.kn, m_min / 2, self.eps)) / self.steps_per_collision

SHEAR_TESTER_FILE = (
    Key("chamber", "width", "width", "length", "mm", "chamber width"),
    Key("chamber", "depth", "depth", "length", "mm", "out-of-plane length of the particles"),
    Key("chamber", "gap", "gap", "length", "mm", "gap between the side walls and the plate"),
    Key("chamber", "lid_mass", "lid_mass", "mass", "g", "mass of the load-carrying lid"),
    Key("particles", "count", "n_particles", "count", "", "particles in the sample"),
    Key("particles", "d_min", "d_min", "length", "mm", "smallest diameter (major axis of a super-ellipse)"),
    Key("particles", "d_max", "d_max", "length", "mm", "largest diameter (uniform in between)"),
    Key("particles", "density", "density", "density", "kg/m^3", "solid density"),
    Key("particles", "aspect", "aspect", "number", "", "super-ellipse aspect ratio A in [0.1, 1] (1 and sharpness 2: discs)"),
    Key("particles", "sharpness", "sharpness", "number", "", "super-ellipse sharpness n in [2, 20]"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (kt = 2/7 kn)"),
    Key("contact", "eps", "eps", "number", "", "restitution (fixed unless fitted)"),
    Key("contact", "mu_r", "mu_r", "number", "", "rolling friction (left out: no rolling resistance)", optional=True),
    Key("protocol", "shear_speed", "shear_speed", "speed", "mm/s", "chamber speed"),
    Key("protocol", "stage_shear", "stage_shear", "length", "mm", "chamber travel per load state"),
    Key("protocol", "settle_fraction", "settle_fraction", "number", "", "last part of each state averaged for nu"),
    Key("protocol", "prep_time", "prep_time", "time", "ms", "compression time under the first load"),
    Key("protocol", "prep_mu", "prep_mu", "number", "", "friction while the sample is poured and compressed"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact duration"),
    Key("numerics", "rebuild_every", "rebuild_every", "count", "", "steps between neighbour rebuilds"),
    Key("numerics", "record_every", "record_every", "count", "", "steps between force records"),
    Key("numerics", "skin", "skin", "number", "", "neighbour skin as a fraction of d_min"),
)
"""The ``--config`` file of the tester (:mod:`dem_jax.scenarios.files`); the loads are not in
it: they are the reference's."""


def quick_tester() -> ShearTester:
    """The smoke-test tester of ``--quick`` (calibrate and run): 120 discs in a 20 mm chamber."""
    return ShearTester(n_particles=120, width=0.02, stage_shear=0.4e-3, prep_time=0.015)


@dataclasses.dataclass(frozen=True)
class TesterRun:
    """The shear tester (:class:`~dem_jax.scenarios.shear_tester.ShearTester`, or the 3-D cell
    :class:`~dem_jax.scenarios.shear_cell_3d.ShearCell3D`) run at one friction ``mu``
    (particles) and ``mu_wall`` (plate and chamber; None: mu)."""

    tester: ShearTester = ShearTester()
    mu: float = 0.75
    mu_wall: Optional[float] = None

    def __post_init__(self):
        if not self.mu >= 0 or (self.mu_wall is not None and not self.mu_wall >= 0):
            raise ValueError(f"TesterRun: mu={self.mu}, mu_wall={self.mu_wall} must be >= 0")


TESTER_RUN_FILE = tuple(k._replace(field="tester." + k.field) for k in SHEAR_TESTER_FILE) + (
    Key("run", "loads", "tester.loads", "force", "N", "normal load of each state, in order", many=True),
    Key("run", "mu", "mu", "number", "", "particle friction"),
    Key("run", "mu_wall", "mu_wall", "number", "", "plate and chamber friction (left out: mu)", optional=True),
)
"""The settings file of ``dem-jax run shear-tester``: the tester's keys and a [run] section
(the friction and the loads of the run; a calibration fits the friction and takes its loads
from the reference)."""


def read_tester(path, base: ShearTester = ShearTester()) -> ShearTester:
    """The tester of a TOML settings file (keys left out keep ``base``'s values); a [run]
    section is read and checked, its loads kept (a calibration replaces them with the
    reference's), its friction left out (a calibration fits it)."""
    return read_run(path, TesterRun(tester=base)).tester


def read_run(path, base: "TesterRun" = None) -> "TesterRun":
    """The :class:`TesterRun` of a TOML settings file (``dem-jax run shear-tester --config``)."""
    return read_settings(path, TesterRun, TESTER_RUN_FILE, base)


def run_section(path) -> list:
    """The keys a (readable) settings file sets in its [run] section."""
    import tomllib

    with open(path, "rb") as f:
        return sorted(tomllib.load(f).get("run", {}))


def tester_text(tester: ShearTester = ShearTester()) -> str:
    """The settings file of ``tester`` with a [run] section (``dem-jax show-config shear-tester``)."""
    return settings_text(TesterRun(tester=tester), TESTER_RUN_FILE,
                         "dem-jax shear tester ([run] is for `dem-jax run`; a calibration fits mu and takes the "
                         "loads from the reference)")


def tester_params(tester: ShearTester, mu=0.5, mu_wall=None, eps=None, eps_wall=None, kn=None, mu_r=None, dtype=None):
    """The contact parameters of the tester (2-D, or the 3-D cell of
    :mod:`~dem_jax.scenarios.shear_cell_3d`): one particle material, wall materials (chamber,
    plate); ContactParams, or RollingParams when the tester has rolling friction.

    mu: particle-particle friction; mu_wall: particle-plate and particle-chamber friction
    (default: mu, the seed's single "dynamic surface friction coefficient"); eps, eps_wall
    restitution (default tester.eps); kn [N/m] (default tester.kn); mu_r rolling friction
    (default tester.mu_r). Values may be traced.
    """
    dtype = dtype or jnp.zeros(()).dtype
    kn = tester.kn if kn is None else kn
    eps = tester.eps if eps is None else eps
    mu_wall = mu if mu_wall is None else mu_wall
    eps_wall = eps if eps_wall is None else eps_wall
    base = make_params(kn=tester.kn, mu=0.5, eps=0.5, n_wall_materials=2, dtype=dtype)
    kn = jnp.asarray(kn, dtype)
    linear = base.replace(
        kn=kn, kt=2.0 / 7.0 * kn,
        mu=jnp.full((1, 1), mu, dtype), eps=jnp.full((1, 1), eps, dtype),
        mu_wall=jnp.full((1, 2), mu_wall, dtype), eps_wall=jnp.full((1, 2), eps_wall, dtype),
        gravity=jnp.asarray([0.0] * (tester.dim - 1) + [-9.81], dtype),
    )
    if tester.mu_r is None:
        if mu_r is not None:
            raise ValueError("tester_params: mu_r given for a tester without rolling friction (ShearTester.mu_r=None)")
        return linear
    mu_r = tester.mu_r if mu_r is None else mu_r
    return RollingParams(linear=linear, mu_r=jnp.full((1, 1), mu_r, dtype), mu_r_wall=jnp.full((1, 2), mu_r, dtype))


def contact_model(tester: ShearTester) -> str:
    """The contact model the tester's parameters belong to."""
    return "linear" if tester.mu_r is None else "linear-rolling"


def _geometry(tester: ShearTester):
    """(walls, bodies, domain_lo, domain_hi) with the chamber and lid at rest."""
    w, h, g = tester.width, tester.fill_height, tester.gap
    travel = tester.shear_speed * tester.dt * tester.n_steps
    plate = make_walls([[-0.25 * w, 0.0]], [[1.25 * w + travel, 0.0]], material=PLATE)
    top = 1.2 * h + 2 * tester.d_max
    chamber = make_walls([[0.0, top], [w, g]], [[0.0, g], [w, top]], material=CHAMBER, body=0)
    lid = make_walls([[w, h + 0.5 * tester.d_max]], [[0.0, h + 0.5 * tester.d_max]], material=CHAMBER, body=1)
    walls = join_walls(plate, chamber, lid)
    # Lid: critically damped on the bed (stiffness ~ kn * discs across / layers).
    layers = max(1.0, h / 2 / tester.d_max)
    k_bed = tester.kn * (w / tester.d_max) / layers
    servo_c = 2.0 * math.sqrt(k_bed * tester.lid_mass)
    bodies = make_bodies(
        [[w / 2, top / 2], [w / 2, h + 0.5 * tester.d_max]],
        axis=[[0.0, 0.0], [0.0, -1.0]], mass=[1.0, tester.lid_mass],
        load_times=[[0.0], [0.0]], load_values=[[0.0], [tester.loads[0]]],
        servo_c=[0.0, servo_c],
    )
    lo = (-0.3 * w, -2 * tester.d_max)
    hi = (1.3 * w + travel, top + 2 * tester.d_max)
    return walls, bodies, lo, hi


def _config(tester: ShearTester, particles, walls, lo, hi, rebuild: str) -> SimConfig:
    """Capacities and grid from the tester alone (not from one sample), so that every
    sample of an ensemble shares one config and one compiled program."""
    skin = tester.skin * tester.d_min
    # discs within reach of the plate, lid and side walls (twice a close-packed row each)
    wall_pairs = int(2 * (2 * tester.width + 2 * tester.fill_height) / tester.d_min) + 64
    config = make_config(
        particles, tester.dt, lo, hi, skin=skin, rebuild=rebuild, rebuild_every=tester.rebuild_every,
        max_neighbors=8, max_wall_contacts=wall_pairs, contact_model=contact_model(tester),
    )
    bound = float(superellipse.bounding_radius(1.0, tester.aspect, tester.sharpness))
    return config.replace(cell_size=tester.d_max * bound + skin)


def prepare(tester: ShearTester, key, progress: bool = False) -> tuple[SimState, SimConfig]:
    """Pour and compress one sample under loads[0] (chamber at rest). Host-side, not traced.

    Returns the compressed state (step reset to 0) and the config for the shear run
    (rebuild="fixed", vmap-friendly). The particle set is decided by ``key``. A 3-D cell is
    prepared by :func:`dem_jax.scenarios.shear_cell_3d.prepare`.
    """
    if tester.dim == 3:
        from .shear_cell_3d import prepare as prepare_3d

        return prepare_3d(tester, key, progress)
    walls, bodies, lo, hi = _geometry(tester)
    h = tester.fill_height
    poly = np.array([[0.0, 0.0], [tester.width, 0.0], [tester.width, h], [0.0, h]])
    groups = [generate.Subgroup(generate.uniform(tester.d_min, tester.d_max), density=tester.density,
                                aspect=tester.aspect, sharpness=tester.sharpness)]
    particles = generate.fill_polygon(key, poly, groups, count=tester.n_particles)
    particles = particles.replace(mass=particles.mass * tester.depth, inertia=particles.inertia * tester.depth)
    params = tester_params(tester, mu=tester.prep_mu)
    config = _config(tester, particles, walls, lo, hi, "adaptive")
    n_prep = int(math.ceil(tester.prep_time / tester.dt / 100)) * 100
    res = run(particles, params, config, n_prep, walls=walls, bodies=bodies, grow=True, progress=progress)
    lid_speed = abs(float(res.state.bodies.s_dot[1]))
    if lid_speed > 0.05 * tester.shear_speed:
        raise ValueError(
            f"ShearTester: the sample has not settled after prep_time={tester.prep_time} s (lid still moving at "
            f"{lid_speed:.3g} m/s); increase prep_time or lid damping"
        )
    shear_config = res.config.replace(rebuild="fixed")
    return start_shear(tester, res.state), shear_config


def prepare_ensemble(tester: ShearTester, keys, progress: bool = False) -> tuple[SimState, SimConfig]:
    """:func:`prepare` one sample per key and stack them along a leading member axis, with
    one config whose capacities fit them all (so one compiled program vmaps over them)."""
    keys = list(keys)
    if not keys:
        raise ValueError("prepare_ensemble: give at least one key")
    preps = [prepare(tester, k) for k in (_progress(keys, "prepare samples") if progress else keys)]
    config = preps[0][1].replace(**{f: max((getattr(c, f) for _, c in preps), key=lambda v: v or 0)
                                    for f in CAPACITY_FIELDS.values()})
    return stack([s for s, _ in preps], config)


def _progress(keys, desc):
    from tqdm.auto import tqdm

    return tqdm(keys, desc=desc, leave=False)


def start_shear(tester: ShearTester, state: SimState) -> SimState:
    """Reset the clock to 0 and set the chamber and lid moving, with the load schedule."""
    t_stage = tester.steps_per_stage * tester.dt
    n_loads = len(tester.loads)
    b = state.bodies
    times = jnp.asarray(np.arange(n_loads) * t_stage, b.load_times.dtype)
    load_times = jnp.stack([times, times])
    load_values = jnp.stack([jnp.zeros(n_loads), jnp.asarray(tester.loads)]).astype(b.load_values.dtype)
    v = jnp.zeros_like(b.vel).at[:, 0].set(tester.shear_speed)
    # The prescribed pose restarts at t = 0 from where preparation left the bodies.
    bodies = b.replace(vel=v, v_ref=v + b.s_dot[:, None] * b.axis, load_times=load_times, load_values=load_values)
    return state.replace(bodies=bodies, step=jnp.zeros_like(state.step))


def shear_observe(state: SimState, params) -> dict:
    """Per-record observables: ``shear`` [N], the force it takes to keep the chamber and lid
    moving (minus the x-force the particles exert on them); ``normal`` [N], the normal force
    the sample carries (the particles' push on the lid: the applied load less the lid's
    damping and inertia); ``lid_y`` [m] the lid height (y in 2-D, z in 3-D); ``plate`` (D,) [N]
    the force the particles exert on the plate."""
    b = state.bodies
    return {"shear": -(b.force[0, 0] + b.force[1, 0]), "normal": b.force[1, -1], "lid_y": b.ref[1, -1],
            "plate": state.wall_force[0]}


def shear_run(tester: ShearTester, state: SimState, params: ContactParams, config: SimConfig,
              checkpoint: bool = False, gradient_memory=None):
    """The shear phase from a prepared state: (final state, records of :func:`shear_observe`
    every ``record_every`` steps). Pure and jittable; vmap it over prepared states.
    gradient_memory [steps]: see :func:`dem_jax.simulate.rollout`."""
    return rollout(state, params, config, tester.n_steps, observe=shear_observe, record_every=tester.record_every,
                   checkpoint=checkpoint, gradient_memory=gradient_memory)


def stage_weights(tester: ShearTester, smooth: float = 0.0, dtype=None):
    """(n_loads, records per stage) averaging weights over the settled part of each state.

    smooth = 0: the plain form, a hard window over the last ``settle_fraction`` of the state.
    smooth > 0: a logistic taper of width ``smooth`` (as a fraction of the state) at the
    window's start; it converges to the plain form as smooth -> 0. Rows sum to 1.
    """
    per = tester.steps_per_stage // tester.record_every
    u = (np.arange(per) + 0.5) / per  # middle of each record interval, in stage units
    start = 1.0 - tester.settle_fraction
    if smooth > 0:
        w = 0.5 * (1.0 + np.tanh(0.5 * (u - start) / smooth))  # logistic
    else:
        w = (u > start).astype(np.float64)
    w = w / w.sum()
    return jnp.asarray(np.tile(w, (len(tester.loads), 1)), dtype or jnp.zeros(()).dtype)


def effective_friction(tester: ShearTester, shear, normal, smooth: float = 0.0):
    """nu_k = <F_shear>_k / <N>_k (seed, section 12) for each load state, from the records
    (..., n_records) of :func:`shear_run`: ``shear`` and ``normal`` (the normal force the
    sample carries; it equals the applied load when the lid is at rest, and the lid's
    damping does not bias it while the sample dilates). Returns (..., n_loads)."""
    n_loads = len(tester.loads)
    per = tester.steps_per_stage // tester.record_every

    def window_mean(x):
        return jnp.sum(x.reshape(x.shape[:-1] + (n_loads, per)) * stage_weights(tester, smooth, x.dtype), axis=-1)

    return window_mean(shear) / window_mean(normal)


def inertial_numbers(tester: ShearTester, height: float) -> np.ndarray:
    """I = (V / H) d_mean sqrt(rho / sigma) per load state, sigma = N / (width depth);
    quasi-static below ~1e-3 .. 1e-2."""
    sigma = np.asarray(tester.loads) / (tester.width * tester.depth)
    d_mean = 0.5 * (tester.d_min + tester.d_max)
    return tester.shear_speed / height * d_mean * np.sqrt(tester.density / sigma)
