"""A 2-D ball mill: torque and power draw versus speed (seed, section 4, Figures 4-6).

Geometry (lengths in m, angles counter-clockwise from +x):

  a drum of ``diameter`` (seed: 5 m) with ``lifters`` (seed: 23) rectangular lifter bars
  of ``lifter_height`` x ``lifter_width`` (the seed does not give them; we take 0.1 x 0.15 m),
  one rigid body turning clockwise (as in the seed) about its centre at N times the critical
  speed (seed: 19.5 rpm), after a start-up ramp.

Charge (seed): steel balls, 5 % by number of 200 mm and equal numbers of 100 and 75 mm,
eps = 0.3, mu = 0.75 (ball-ball and ball-liner), a 50 % fill: the settled bed at rest covers
``fill`` of the mill's cross-section (the number of balls is chosen from an assumed bed
solid fraction, and the fill actually reached is measured and reported by :func:`prepare`).

Outcome: the torque the charge exerts on the mill and the power the mill delivers to the
charge, -(torque x spin), time-averaged after ``spin_up`` revolutions over ``measure``
revolutions; W per metre of mill length (discs are cylinders 1 m long: masses kg/m).

Scalings (say them with every result):
- Stiffness kn = 1e7 N/m (per metre) keeps the overlap at the bottom of the charge near 1 %
  of a 100 mm ball; 20 steps per collision of the lightest (75 mm) pair at eps = 1.
- 2-D discs, not spheres; the seed's mill is 2-D too.
- The mill turns at constant speed (no motor or mill inertia), as in the seed.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate
from ..contact import ContactParams, collision_time, make_params, with_mu_eps
from ..particles import superellipse
from ..simulate import rollout, run
from ..state import SimConfig, SimState, make_config
from ..walls import shapes
from ..walls.bodies import make_bodies
from .files import Key

RPM = 2 * math.pi / 60  # rad/s per rpm


@dataclasses.dataclass(frozen=True)
class BallMill:
    """The mill, its charge and the run plan (SI units; defaults are the seed's case)."""

    diameter: float = 5.0
    lifters: int = 23
    lifter_height: float = 0.1
    lifter_width: float = 0.15
    fill: float = 0.5
    sizes: tuple = ((0.2, 0.05), (0.1, 0.475), (0.075, 0.475))  # (diameter [m], fraction by number)
    density: float = 7800.0
    bed_solid_fraction: float = 0.82  # assumed, to size the charge; the reached fill is measured
    critical_rpm: float = 19.5
    mu: float = 0.75
    eps: float = 0.3
    kn: float = 1e7
    steps_per_collision: int = 20
    ramp_revolutions: float = 0.25
    spin_up: float = 1.0  # revolutions before measuring
    measure: float = 2.0  # revolutions measured
    record_every: int = 10
    settle_steps: int = 40_000
    aspect: float = 1.0  # super-ellipse charge (seed eq. 1): the sizes are major axes
    sharpness: float = 2.0

    def __post_init__(self):
        superellipse.check_ranges(self.d_min / 2, self.aspect, self.sharpness)
        check_mill(self, ("diameter", "lifter_height", "lifter_width", "density", "critical_rpm", "kn"), 0.9, 0.91)

    @classmethod
    def scaled(cls, scale: float = 20.0, **kw) -> "BallMill":
        """The seed's mill shrunk by ``scale`` in diameter: lifters by 2 scale, ball sizes by
        scale / 2, kn by scale (overlaps stay the same fraction of a ball), the critical speed
        of the smaller mill (x sqrt(scale)); 1.5 revolutions measured. At 20: a 0.25 m mill
        with 20, 10 and 7.5 mm balls, 23 lifters of 5 x 7.5 mm, about 270 balls."""
        base = cls()
        small = dict(diameter=base.diameter / scale, lifter_height=base.lifter_height / (2 * scale),
                     lifter_width=base.lifter_width / (2 * scale), sizes=tuple((d / (scale / 2), f) for d, f in base.sizes),
                     critical_rpm=base.critical_rpm * math.sqrt(scale), kn=base.kn / scale, measure=1.5)
        return cls(**{**small, **kw})

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def d_min(self) -> float:
        return float(min(d for d, _ in self.sizes))

    @property
    def n_balls(self) -> int:
        """Balls for a bed of ``fill`` of the cross-section at ``bed_solid_fraction``."""
        mean_area = sum(f * math.pi * d * d / 4 for d, f in self.sizes) * self.area_ratio
        return int(round(self.fill * math.pi * self.radius**2 * self.bed_solid_fraction / mean_area))

    @property
    def dt(self) -> float:
        """[s] ``steps_per_collision`` steps of the lightest pair's contact at eps = 1 (the
        shortest for any eps, so every restitution of a sensitivity study shares one dt)."""
        m = self.density * math.pi * (self.d_min / 2) ** 2 * self.area_ratio
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    @property
    def area_ratio(self) -> float:
        """A body's area over that of the disc of its major axis (1 for balls)."""
        return superellipse.area_ratio(self.aspect, self.sharpness)

    def omega(self, speed: float) -> float:
        """Mill spin [rad/s] at ``speed`` x critical; negative: clockwise."""
        return -speed * self.critical_rpm * RPM

    def steps(self, speed: float, revolutions: float) -> int:
        """Whole records covering ``revolutions`` at ``speed``."""
        n = revolutions * 2 * math.pi / abs(self.omega(speed)) / self.dt
        return max(1, int(round(n / self.record_every))) * self.record_every


def check_mill(mill, positive: tuple, fill_max: float, packing_max: float) -> None:
    """Raise ValueError naming every invalid field of a mill (2-D or 3-D): the ``positive``
    fields > 0, 0 < fill < ``fill_max``, 0 < bed_solid_fraction < ``packing_max``, the run plan's
    revolutions, and the size mix (diameter, number fraction) rows summing to 1."""
    bad = [k for k in positive if not getattr(mill, k) > 0]
    if not 0 < mill.fill < fill_max:
        bad.append("fill")
    if not 0 < mill.bed_solid_fraction < packing_max:
        bad.append("bed_solid_fraction")
    if not (mill.measure > 0 and mill.spin_up >= mill.ramp_revolutions >= 0):
        bad += ["measure/spin_up/ramp_revolutions"]
    sizes = np.asarray(mill.sizes, np.float64)
    if sizes.ndim != 2 or sizes.shape[1] != 2 or np.any(sizes <= 0) or not np.isclose(sizes[:, 1].sum(), 1.0):
        bad.append("sizes")
    if bad:
        raise ValueError(f"{type(mill).__name__}: invalid {', '.join(f'{k}={getattr(mill, k, None)!r}' for k in bad)} "
                         "(sizes: (diameter, number fraction) rows with fractions summing to 1)")


def mill_params(mill: BallMill, mu=None, eps=None, mu_wall=None, eps_wall=None, kn=None, dtype=None) -> ContactParams:
    """Contact parameters: ball-ball mu, eps; ball-liner tied to them unless given."""
    mu = mill.mu if mu is None else mu
    eps = mill.eps if eps is None else eps
    return make_params(kn=mill.kn if kn is None else kn, mu=mu, eps=eps, mu_wall=mu if mu_wall is None else mu_wall,
                       eps_wall=eps if eps_wall is None else eps_wall, dtype=dtype)


def shell(mill: BallMill):
    """The mill's liner: one closed outline of arcs and lifter bars, body 0."""
    return shapes.drum((0.0, 0.0), mill.radius, lifters=mill.lifters, lifter_height=mill.lifter_height,
                       lifter_width=mill.lifter_width, first_lifter=-0.5 * math.pi, arcs_between=2, body=0)


def _box(mill: BallMill):
    reach = 1.02 * mill.radius
    return (-reach, -reach), (reach, reach)


def prepare(mill: BallMill, key, progress: bool = False):
    """Fill the mill with its charge and let it settle at rest (not differentiated); a charge
    of super-ellipses is poured in layers (dem_jax.generate.pour).

    Returns (particles at rest, a dict with the fill reached: ``fill`` = bed area / mill area,
    the bed area estimated as the balls' area / ``bed_solid_fraction`` measured in the bed).
    """
    walls = shell(mill)
    inner = mill.radius - 1.05 * mill.lifter_height  # the fill region clears the lifters
    t = np.linspace(0, 2 * np.pi, 97)[:-1]
    poly = inner * np.stack([np.cos(t), np.sin(t)], axis=1)
    groups = [generate.Subgroup(generate.constant(d), fraction=f, density=mill.density, aspect=mill.aspect,
                                sharpness=mill.sharpness) for d, f in mill.sizes]
    params = mill_params(mill)
    lo, hi = _box(mill)
    settle = dict(dt=mill.dt, max_steps=mill.settle_steps, check_every=5_000, progress=progress, bodies=make_bodies([[0.0, 0.0]]))
    if mill.area_ratio == 1.0:
        loose = generate.fill_polygon(key, poly, groups, count=mill.n_balls)
        bed = generate.settle(loose, walls, params, lo, hi, **settle)
    else:  # the bounding circles of non-round bodies jam a single fill: pour in layers
        bed = generate.pour(key, poly, groups, mill.n_balls, walls, params, lo, hi, **settle)
    return bed, {"n_balls": int(bed.n), "fill": bed_fill(mill, bed)}


def bed_fill(mill: BallMill, particles) -> float:
    """The fraction of the mill's cross-section the settled bed covers (:func:`segment_fill`
    of the balls' tops)."""
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    return segment_fill(pos[:, 0], pos[:, 1] + r, mill.radius, 2 * float(r.max()))


def segment_fill(x, top, radius: float, width: float) -> float:
    """The fraction of a circle of ``radius`` [m] (centred at 0) below a bed's free surface:
    the mean over columns ``width`` [m] wide in ``x`` [m] of the highest ball ``top`` [m] in
    each, turned into the area of the circular segment below it."""
    column = np.floor(np.asarray(x) / width).astype(int)
    surface = float(np.mean([np.max(top[column == c]) for c in np.unique(column)]))
    h = np.clip(surface, -radius, radius)
    theta = 2 * math.acos(-h / radius)  # central angle of the segment below the surface
    return float((theta - math.sin(theta)) / (2 * math.pi))


def config(mill: BallMill, particles) -> SimConfig:
    lo, hi = _box(mill)
    return make_config(particles, mill.dt, lo, hi, walls=shell(mill), skin=0.4 * mill.d_min, max_neighbors=16)


def mill_bodies(mill: BallMill, speed: float, dtype=None):
    omega = mill.omega(speed)
    ramp = mill.ramp_revolutions * 2 * math.pi / abs(omega)
    return make_bodies([[0.0, 0.0]], omega=[omega], ramp_time=[ramp], dtype=dtype)


def mill_observe(state: SimState, params) -> dict:
    b = state.bodies
    return {"power": b.power[0], "torque": b.torque[0]}


def power_draw(mill: BallMill, particles, speed: float, params=None, cfg=None, progress: bool = False) -> dict:
    """Run the mill at ``speed`` (fraction of critical) and return the records and the
    time-averaged torque [N m/m] and power [W/m] over the measured revolutions."""
    params = mill_params(mill) if params is None else params
    cfg = config(mill, particles) if cfg is None else cfg
    walls = shell(mill)
    n_spin, n_meas = mill.steps(speed, mill.spin_up), mill.steps(speed, mill.measure)
    res = run(particles, params, cfg, n_spin + n_meas, walls=walls, bodies=mill_bodies(mill, speed),
              observe=mill_observe, record_every=mill.record_every, grow=True, progress=progress, max_overlap=0.2)
    k = n_spin // mill.record_every
    rec = {name: np.asarray(v) for name, v in res.records.items()}
    return {"speed": speed, "power": float(rec["power"][k:].mean()), "torque": float(rec["torque"][k:].mean()),
            "records": rec, "state": res.state, "config": res.config, "dt": mill.dt}


def window_power(mill: BallMill, state: SimState, params: ContactParams, cfg: SimConfig, speed: float) -> float:
    """Mean power [W/m] over ``measure`` revolutions continuing from a spun-up ``state``
    (the final state of :func:`power_draw`), with the host driver's checks."""
    n = mill.steps(speed, mill.measure)
    res = run(state, params, cfg, n, observe=mill_observe, record_every=mill.record_every, max_overlap=0.2)
    return float(np.mean(np.asarray(res.records["power"])))


def power_jacobian(mill: BallMill, state: SimState, params: ContactParams, cfg: SimConfig, speed: float,
                   gradient_memory=None):
    """Forward-mode derivative of the mean power over ``measure`` revolutions continuing from
    a spun-up ``state``, with respect to (mu, eps) (ball-ball and ball-liner tied).

    Returns (mean power [W/m], (dP/dmu, dP/deps) [W/m]). gradient_memory [steps]: see
    dem_jax.simulate.rollout (None: exact tangents, which grow exponentially in a chaotic
    charge). Raises ValueError when the run sets an error flag (use :func:`power_draw`'s
    config, whose capacities have grown to fit).
    """
    n = mill.steps(speed, mill.measure)
    cfg = cfg.replace(rebuild="adaptive")
    mu0, eps0 = float(params.mu.ravel()[0]), float(params.eps.ravel()[0])

    def mean_power(theta):
        fin, rec = rollout(state, with_mu_eps(params, theta[0], theta[1]), cfg, n, observe=mill_observe,
                           record_every=mill.record_every, gradient_memory=gradient_memory)
        p = jnp.mean(rec["power"])
        return p, (p, fin.diag.flags)

    theta = jnp.asarray([mu0, eps0], state.particles.pos.dtype)
    jac, (value, flags) = jax.jit(jax.jacfwd(mean_power, has_aux=True))(theta)
    if int(flags):
        from ..errors import ErrorCode

        raise ValueError(f"power_jacobian: the run set {ErrorCode(int(flags))!r}; grow the config with power_draw first")
    return float(value), tuple(float(v) for v in jac)


@dataclasses.dataclass(frozen=True)
class MillRun:
    """The ball mill (:class:`BallMill`) and its speed, a fraction
    of the critical speed."""

    mill: BallMill = BallMill()
    speed: float = 0.8

    def __post_init__(self):
        if not 0 < self.speed < 3:
            raise ValueError(f"MillRun: speed={self.speed} must be a fraction of the critical speed in (0, 3)")


_M = "mill."
MILL_FILE = (
    Key("mill", "diameter", _M + "diameter", "length", "m", "shell diameter"),
    Key("mill", "lifters", _M + "lifters", "count", "", "lifter bars"),
    Key("mill", "lifter_height", _M + "lifter_height", "length", "m", "lifter height"),
    Key("mill", "lifter_width", _M + "lifter_width", "length", "m", "lifter width"),
    Key("mill", "critical_rpm", _M + "critical_rpm", "number", "", "critical speed [rpm]"),
    Key("run", "speed", "speed", "number", "", "mill speed as a fraction of critical"),
    Key("charge", "fill", _M + "fill", "number", "", "fraction of the mill's area the settled charge fills"),
    Key("charge", "sizes", _M + "sizes", "size-fractions", "cm", "[ball diameter, fraction by number] pairs"),
    Key("charge", "density", _M + "density", "density", "kg/m^3", "ball density"),
    Key("charge", "aspect", _M + "aspect", "number", "", "super-ellipse aspect ratio A in [0.1, 1] (1 and sharpness 2: balls)"),
    Key("charge", "sharpness", _M + "sharpness", "number", "", "super-ellipse sharpness n in [2, 20]"),
    Key("contact", "mu", _M + "mu", "number", "", "friction (balls and liner)"),
    Key("contact", "eps", _M + "eps", "number", "", "restitution (balls and liner)"),
    Key("contact", "kn", _M + "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "spin_up", _M + "spin_up", "number", "", "revolutions before measuring"),
    Key("run", "measure", _M + "measure", "number", "", "revolutions measured"),
    Key("numerics", "steps_per_collision", _M + "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "record_every", _M + "record_every", "count", "", "steps between records"),
    Key("numerics", "settle_steps", _M + "settle_steps", "count", "", "most steps to settle the charge"),
)
"""The settings file of ``dem-jax run ball-mill`` (:mod:`dem_jax.scenarios.files`)."""
