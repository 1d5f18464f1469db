"""A slice of the ball mill in 3-D: spheres in a turning drum with lifter bars (seed, section 4).

The seed's mill (:mod:`dem_jax.scenarios.ball_mill`) is 2-D. Here its cross-section is a drum
of triangles about the y axis (:func:`dem_jax.walls.planes.drum_triangles`: ``sides`` panels and
``lifters`` bars of ``lifter_height`` x ``lifter_width``) in a domain periodic along y over
``length`` (a slice of a long mill: no end walls), charged with steel balls of the seed's size
mix to ``fill`` of the cross-section at a 3-D bed solid fraction, and turned about y at N times
the critical speed after a start-up ramp. Outcome: the torque the charge exerts on the mill
and the power it delivers, -(torque x spin), time-averaged after ``spin_up`` revolutions over
``measure`` revolutions, per metre of mill length (the 2-D mill's per metre of depth).

Scalings (say them with every result): :meth:`BallMill3D.scaled` shrinks the seed's mill as
:meth:`~dem_jax.scenarios.ball_mill.BallMill.scaled` does; kn [N/m] keeps the overlap of the
lightest balls' impacts near 1-2 % of a diameter; ``steps_per_collision`` steps per contact of
the lightest pair at eps = 1; the mill turns at constant speed (no motor inertia), as in the
seed.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from .. import generate
from ..contact import ContactParams, collision_time, make_params
from ..particles.spheres import make_spheres
from ..simulate import run
from ..state import SimConfig, make_config
from ..walls.bodies import make_bodies
from ..walls.planes import drum_triangles
from .ball_mill import MILL_FILE, RPM, MillRun, check_mill, mill_observe, segment_fill
from .files import Key

AXIS = (0.0, 1.0, 0.0)  # the mill turns about y; gravity along -z


@dataclasses.dataclass(frozen=True)
class BallMill3D:
    """The mill slice, its charge and the run plan (SI units; defaults: the seed's mill with a
    slice four of its largest balls long)."""

    diameter: float = 5.0
    length: float = 0.8  # the periodic slice along the axis [m]
    lifters: int = 23
    lifter_height: float = 0.1
    lifter_width: float = 0.15
    sides: int = 92  # mantle panels
    fill: float = 0.5
    sizes: tuple = ((0.2, 0.05), (0.1, 0.475), (0.075, 0.475))  # (diameter [m], fraction by number)
    density: float = 7800.0
    bed_solid_fraction: float = 0.6  # assumed, to size the charge; the reached fill is measured
    critical_rpm: float = 19.5
    mu: float = 0.75
    eps: float = 0.3
    kn: float = 1e7
    steps_per_collision: int = 20
    ramp_revolutions: float = 0.25
    spin_up: float = 0.75  # revolutions before measuring
    measure: float = 1.0  # revolutions measured
    record_every: int = 20
    settle_steps: int = 60_000

    def __post_init__(self):
        check_mill(self, ("diameter", "length", "lifter_height", "lifter_width", "density", "critical_rpm", "kn"),
                   0.8, 0.74)
        sag = self.radius * (1 - math.cos(math.pi / max(self.sides, 3)))
        if self.sides < 3 or self.lifters < 0 or (self.lifters and not sag < self.lifter_height < self.radius):
            raise ValueError(f"BallMill3D: sides={self.sides} (>= 3) and lifter_height={self.lifter_height} m must leave "
                             f"the lifters standing out of the panels: {sag:.3g} m (their sag) < lifter_height < radius")
        cell = self.d_max + self.skin
        if self.length < 3 * cell:
            raise ValueError(f"BallMill3D: length={self.length} m is below 3 cells of the periodic slice "
                             f"(3 x (d_max + skin) = {3 * cell:.4g} m); make the slice longer")

    @classmethod
    def scaled(cls, scale: float = 20.0, **kw) -> "BallMill3D":
        """The seed's mill shrunk by ``scale`` in diameter: lifters by 2 scale, ball sizes and
        the slice by scale / 2, kn by scale^2 / 2 (impact overlaps stay the same fraction of a
        ball: v^2 ~ g D, m ~ d^3), the critical speed of the smaller mill (x sqrt(scale)). At
        20: a 0.25 m mill, 20, 10 and 7.5 mm balls, 23 lifters of 5 x 7.5 mm, an 8 cm slice,
        about 2 100 balls."""
        base = cls()
        small = dict(diameter=base.diameter / scale, length=base.length / (scale / 2),
                     lifter_height=base.lifter_height / (2 * scale), lifter_width=base.lifter_width / (2 * scale),
                     sizes=tuple((d / (scale / 2), f) for d, f in base.sizes),
                     critical_rpm=base.critical_rpm * math.sqrt(scale), kn=base.kn / (scale * scale / 2))
        return cls(**{**small, **kw})

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def d_min(self) -> float:
        return float(min(d for d, _ in self.sizes))

    @property
    def d_max(self) -> float:
        return float(max(d for d, _ in self.sizes))

    @property
    def skin(self) -> float:
        return 0.4 * self.d_min

    @property
    def n_balls(self) -> int:
        """Balls for a bed of ``fill`` of the slice's volume at ``bed_solid_fraction``."""
        mean_volume = sum(f * math.pi * d**3 / 6 for d, f in self.sizes)
        return int(round(self.fill * math.pi * self.radius**2 * self.length * self.bed_solid_fraction / mean_volume))

    @property
    def dt(self) -> float:
        """[s] ``steps_per_collision`` steps of the lightest pair's contact at eps = 1."""
        m = self.density * math.pi * self.d_min**3 / 6
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    def omega(self, speed: float) -> float:
        """Mill spin [rad/s] about +y at ``speed`` x critical (negative, as the 2-D mill's)."""
        return -speed * self.critical_rpm * RPM

    def steps(self, speed: float, revolutions: float) -> int:
        """Whole records covering ``revolutions`` at ``speed``."""
        n = revolutions * 2 * math.pi / abs(self.omega(speed)) / self.dt
        return max(1, int(round(n / self.record_every))) * self.record_every


def mill_params(mill: BallMill3D, mu=None, eps=None, kn=None, dtype=None) -> ContactParams:
    """Contact parameters, ball-ball and ball-liner alike; gravity along -z."""
    mu = mill.mu if mu is None else mu
    eps = mill.eps if eps is None else eps
    return make_params(kn=mill.kn if kn is None else kn, mu=mu, eps=eps, mu_wall=mu, eps_wall=eps,
                       gravity=(0.0, 0.0, -9.81), dtype=dtype)


def shell(mill: BallMill3D, dtype=None):
    """The liner: the mantle and lifters as triangles on body 0, a diameter longer than the
    slice at each end (the domain wraps along y inside it)."""
    return drum_triangles((0.0, 0.0, 0.0), mill.radius, mill.length + 2 * mill.d_max, sides=mill.sides, caps=False,
                          lifters=mill.lifters, lifter_height=mill.lifter_height, lifter_width=mill.lifter_width,
                          first_lifter=-0.5 * math.pi, body=0, dtype=dtype)


def _box(mill: BallMill3D):
    reach = 1.02 * mill.radius
    return (-reach, -0.5 * mill.length, -reach), (reach, 0.5 * mill.length, reach)


def _diameters(mill: BallMill3D) -> np.ndarray:
    """(n_balls,) the charge's diameters in the size mix's proportions, largest first."""
    n = mill.n_balls
    counts = [int(round(f * n)) for _, f in mill.sizes]
    counts[-1] = n - sum(counts[:-1])
    d = np.concatenate([np.full(c, size) for (size, _), c in zip(mill.sizes, counts)])
    return np.sort(d)[::-1]


def prepare(mill: BallMill3D, key, progress: bool = False):
    """Charge the mill and let the charge settle at rest (not differentiated): batches of balls
    on lattices (:func:`dem_jax.generate.cylinder_lattice`, the pitch of each batch's largest
    ball; the largest balls first) above the bed so far, clear of the lifters, each batch settled
    before the next; the key decides the balls' jitter in their lattice cells.

    Returns (spheres at rest, a dict with n_balls and the fill reached: the circular segment
    below the bed's free surface over the cross-section).
    """
    d = _diameters(mill)
    k_jit = jax.random.split(key)[1]
    walls, params, (lo, hi) = shell(mill), mill_params(mill), _box(mill)
    held = make_bodies([[0.0, 0.0, 0.0]], turn_axis=[AXIS])
    pos = np.zeros((0, 3))
    placed = 0
    while placed < len(d):
        top = float(np.max(pos[:, 2] + d[:placed] / 2)) if placed else -math.inf
        pitch = 1.05 * d[placed]
        sites = generate.cylinder_lattice((0.0, 0.0, 0.0), mill.radius, mill.length, pitch,
                                          clearance=1.05 * mill.lifter_height, above=top)
        take = min(len(sites), len(d) - placed)
        if take == 0:
            raise ValueError(f"BallMill3D: the mill is full after {placed} of {len(d)} balls (fill={mill.fill}, "
                             f"bed_solid_fraction={mill.bed_solid_fraction}); lower the fill")
        jitter = np.asarray(jax.random.uniform(jax.random.fold_in(k_jit, placed), (take, 3), minval=-0.4, maxval=0.4))
        new = sites[:take] + jitter * (pitch - d[placed:placed + take])[:, None]
        pos = np.concatenate([pos, new])
        placed += take
        loose = make_spheres(pos, d[:placed] / 2, density=mill.density)
        bed = generate.settle(loose, walls, params, lo, hi, tol=1e-4 if placed == len(d) else 1e-2,
                              max_steps=mill.settle_steps, check_every=5_000, dt=mill.dt, progress=progress,
                              bodies=held, periodic_y=True)
        pos = np.asarray(bed.pos, np.float64)
    return bed, {"n_balls": int(bed.n), "fill": bed_fill(mill, bed)}


def bed_fill(mill: BallMill3D, particles) -> float:
    """The fraction of the mill's cross-section below the settled bed's free surface."""
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    return segment_fill(pos[:, 0], pos[:, 2] + r, mill.radius, 2 * float(r.max()))


def config(mill: BallMill3D, particles) -> SimConfig:
    lo, hi = _box(mill)
    return make_config(particles, mill.dt, lo, hi, walls=shell(mill), skin=mill.skin, max_neighbors=16,
                       periodic_y=True)


def mill_bodies(mill: BallMill3D, speed: float, dtype=None):
    omega = mill.omega(speed)
    ramp = mill.ramp_revolutions * 2 * math.pi / abs(omega)
    return make_bodies([[0.0, 0.0, 0.0]], omega=[omega], ramp_time=[ramp], turn_axis=[AXIS], dtype=dtype)


def power_draw(mill: BallMill3D, particles, speed: float, params=None, cfg=None, progress: bool = False) -> dict:
    """Run the mill at ``speed`` (fraction of critical) and return the records and the
    time-averaged torque [N m/m] and power [W/m] per metre of mill over the measured revolutions."""
    params = mill_params(mill) if params is None else params
    cfg = config(mill, particles) if cfg is None else cfg
    n_spin, n_meas = mill.steps(speed, mill.spin_up), mill.steps(speed, mill.measure)
    res = run(particles, params, cfg, n_spin + n_meas, walls=shell(mill), bodies=mill_bodies(mill, speed),
              observe=mill_observe, record_every=mill.record_every, grow=True, progress=progress, max_overlap=0.2)
    k = n_spin // mill.record_every
    rec = {name: np.asarray(v) for name, v in res.records.items()}
    return {"speed": speed, "power": float(rec["power"][k:].mean()) / mill.length,
            "torque": float(rec["torque"][k:].mean()) / mill.length, "records": rec, "state": res.state,
            "config": res.config, "dt": mill.dt}


@dataclasses.dataclass(frozen=True)
class Mill3DRun(MillRun):
    """The 3-D mill slice (:class:`BallMill3D`) and its speed, a fraction of the critical speed."""

    mill: BallMill3D = BallMill3D.scaled()


def small_mill() -> BallMill3D:
    """A 6 cm slice of about 170 balls of 4 and 5 mm, a quarter revolution measured (tests, --quick)."""
    return BallMill3D(diameter=0.06, length=0.022, lifters=4, lifter_height=0.005, lifter_width=0.004, sides=24,
                      fill=0.3, sizes=((0.005, 0.5), (0.004, 0.5)), kn=1e3, critical_rpm=172.7, spin_up=0.25,
                      measure=0.25, settle_steps=40_000)


MILL_3D_FILE = tuple(k for k in MILL_FILE if k.name not in ("aspect", "sharpness", "kn")) + (
    Key("mill", "length", "mill.length", "length", "m", "the slice along the axis (periodic)"),
    Key("mill", "sides", "mill.sides", "count", "", "flat panels of the mantle"),
    Key("charge", "bed_solid_fraction", "mill.bed_solid_fraction", "number", "", "assumed, to size the charge"),
    Key("contact", "kn", "mill.kn", "stiffness", "N/m", "normal stiffness"),
)
"""The settings file of ``dem-jax run ball-mill --dim 3`` (:mod:`dem_jax.scenarios.files`)."""
