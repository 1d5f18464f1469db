"""A centrifugal mill: charge profiles at 25, 50 and 75 % loading (seed, section 5, Figure 10).

Geometry (seed, after Hoyer): a cylinder of ``diameter`` 30 cm whose centre moves on a circle
of ``path_diameter`` 12 cm (the arm turns at ``rpm`` = 1000 about the pivot) while the cylinder
"counter-rotates at the same rate": we read this as relative to the arm, ``spin_ratio`` = -1,
so that the cylinder's absolute spin W (1 + spin_ratio) is zero and it translates round its
path (``spin_ratio`` = -2 is the other reading, an absolute spin of -W, which plasters the
charge round the whole shell); one rigid body with a prescribed orbit (dem_jax/walls/bodies.py),
four flat lifters (``lifter_height`` x ``lifter_width``, ours: the seed gives
none), uniform 6 mm discs filling ``loading`` of the cross-section (as a bed at
``bed_solid_fraction``). Start-up ramp of ``ramp_revolutions`` arm turns.

Frames: the charge is thrown outwards from the pivot, so its profile is steady, if at all, in
the **arm frame**: axes through the cylinder's centre, x along the arm (pivot -> centre).
Outcomes: the time-averaged occupancy map in that frame (the profile), its steadiness (the
coefficient of variation over time of the charge's angular occupancy, mean over 10-degree
sectors, 0 for a profile fixed in the arm frame), and the mean torque and power the cylinder
delivers to the charge (W per metre of depth).

Scalings: kn = 2e7 N/m keeps the overlap near 1 % of a disc under the ~235 g at the rim;
20 steps per collision; discs, 2-D, 1 m deep (kg/m, W/m).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..contact import collision_time, make_params
from ..particles import make_discs
from ..simulate import run
from ..state import make_config
from ..walls import shapes
from ..walls.bodies import make_bodies
from .files import Key

RPM = 2 * math.pi / 60


@dataclasses.dataclass(frozen=True)
class CentrifugalMill:
    """The mill, its charge and the run plan (SI units; defaults are the seed's case)."""

    diameter: float = 0.30
    path_diameter: float = 0.12
    rpm: float = 1000.0
    spin_ratio: float = -1.0  # the cylinder's spin relative to the arm's, in the arm frame
    lifters: int = 4
    lifter_height: float = 0.015
    lifter_width: float = 0.006
    loading: float = 0.5
    particle_diameter: float = 0.006
    density: float = 2700.0
    bed_solid_fraction: float = 0.85
    mu: float = 0.5
    eps: float = 0.5
    kn: float = 2.0e7
    steps_per_collision: int = 20
    ramp_revolutions: float = 1.0
    spin_up: float = 3.0  # arm revolutions before measuring (ramp included)
    measure: float = 4.0  # arm revolutions measured
    record_every: int = 100

    def __post_init__(self):
        bad = [k for k in ("diameter", "path_diameter", "rpm", "particle_diameter", "density", "kn", "measure")
               if not getattr(self, k) > 0]
        if not 0 < self.loading < 0.9:
            bad.append("loading (a fraction of the cross-section in (0, 0.9))")
        if not 0 < self.lifter_height < 0.25 * self.diameter:
            bad.append("lifter_height")
        if not self.spin_up >= self.ramp_revolutions >= 0:
            bad.append("spin_up/ramp_revolutions")
        if bad:
            raise ValueError(f"CentrifugalMill: invalid {', '.join(bad)} ({self!r})")

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def arm(self) -> float:
        return 0.5 * self.path_diameter

    @property
    def omega(self) -> float:
        return self.rpm * RPM

    @property
    def n_discs(self) -> int:
        area = self.loading * math.pi * self.radius**2 * self.bed_solid_fraction
        return int(round(area / (math.pi / 4 * self.particle_diameter**2)))

    @property
    def dt(self) -> float:
        m = self.density * math.pi * (self.particle_diameter / 2) ** 2
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    def steps(self, revolutions: float) -> int:
        n = revolutions * 2 * math.pi / self.omega / self.dt
        return max(1, int(round(n / self.record_every))) * self.record_every


def mill_params(mill: CentrifugalMill, mu=None, eps=None, dtype=None):
    mu = mill.mu if mu is None else mu
    eps = mill.eps if eps is None else eps
    return make_params(kn=mill.kn, mu=mu, eps=eps, mu_wall=mu, eps_wall=eps, dtype=dtype)


def shell(mill: CentrifugalMill):
    """The cylinder with its lifters, body 0, centred at (arm, 0) at t = 0 (pivot at the origin)."""
    return shapes.drum((mill.arm, 0.0), mill.radius, lifters=mill.lifters, lifter_height=mill.lifter_height,
                       lifter_width=mill.lifter_width, first_lifter=-0.5 * math.pi, arcs_between=2, body=0)


def _box(mill: CentrifugalMill):
    reach = 1.03 * (mill.arm + mill.radius)
    return (-reach, -reach), (reach, reach)


def prepare(mill: CentrifugalMill, key=None):
    """The charge in the still mill: a hexagonal lattice of the discs (a 2 % gap between
    them), the lowest ``n_discs`` sites inside the lifters' circle, at rest (the start-up ramp
    packs it against the shell: at 1000 rpm the field is ~100 times gravity). With a jax
    random ``key`` each disc is shifted by up to 0.9 % of its diameter (ensemble members)."""
    d = mill.particle_diameter
    pitch = 1.02 * d
    inner = mill.radius - mill.lifter_height - 0.6 * d
    xs = np.arange(-inner, inner, pitch)
    rows = [np.stack([xs + (0.5 * pitch if i % 2 else 0.0), np.full(xs.size, y)], axis=1)
            for i, y in enumerate(np.arange(-inner, inner, pitch * math.sqrt(3) / 2))]
    pts = np.concatenate(rows)
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < inner]
    if pts.shape[0] < mill.n_discs:
        raise ValueError(f"CentrifugalMill: loading {mill.loading} needs {mill.n_discs} discs; the lattice holds "
                         f"{pts.shape[0]}; lower loading or bed_solid_fraction")
    pts = pts[np.argsort(pts[:, 1], kind="stable")[: mill.n_discs]] + [mill.arm, 0.0]
    if key is not None:
        pts = pts + 0.009 * d / math.sqrt(2) * np.asarray(jax.random.uniform(key, pts.shape, minval=-1.0, maxval=1.0))
    return make_discs(pts, radius=0.5 * d, density=mill.density)


def mill_bodies(mill: CentrifugalMill, dtype=None):
    ramp = mill.ramp_revolutions * 2 * math.pi / mill.omega
    spin = mill.omega * (1.0 + mill.spin_ratio)  # absolute
    return make_bodies([[mill.arm, 0.0]], orbit_radius=[mill.arm], orbit_omega=[mill.omega], omega=[spin],
                       ramp_time=[ramp], dtype=dtype)


def observe(state, params):
    """Per record: the charge in the arm frame (positions about the cylinder's centre, x along
    the arm), and the cylinder's torque and power."""
    b = state.bodies
    pivot = b.ref0[0] - jnp.stack([b.orbit_radius[0], 0.0])
    arm = b.ref[0] - pivot
    c, s = arm / jnp.linalg.norm(arm)
    d = state.particles.pos - b.ref[0]
    local = jnp.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    return {"local": local, "torque": b.torque[0], "power": b.power[0]}


def profile(local, radius: float, bins: int = 60):
    """(bins, bins) the fraction of records in which each square bin of the arm frame holds a
    disc centre (time-averaged occupancy), over -radius..radius; (R, N, 2) positions."""
    edges = np.linspace(-radius, radius, bins + 1)
    occ = np.zeros((bins, bins))
    for q in np.asarray(local):
        h, _, _ = np.histogram2d(q[:, 0], q[:, 1], bins=[edges, edges])
        occ += h > 0
    return occ / len(local)


def steadiness(local, sectors: int = 36) -> float:
    """The charge's angular occupancy in the arm frame per record (the fraction of discs in each
    of ``sectors`` sectors about the centre), its coefficient of variation over time, averaged
    over the sectors weighted by their mean share: 0 for a charge whose profile is fixed in the
    arm frame, larger the more it moves about."""
    q = np.asarray(local)
    ang = np.arctan2(q[..., 1], q[..., 0])
    k = np.clip(((ang + np.pi) / (2 * np.pi) * sectors).astype(int), 0, sectors - 1)
    share = np.stack([np.bincount(row, minlength=sectors) for row in k]) / q.shape[1]
    mean, std = share.mean(axis=0), share.std(axis=0)
    return float(np.sum(std) / np.sum(mean))


def config_for(mill: CentrifugalMill, particles):
    """The run's config: a skin of 0.4 diameters, 12 neighbour slots."""
    lo, hi = _box(mill)
    return make_config(particles, mill.dt, lo, hi, walls=shell(mill), skin=0.4 * mill.particle_diameter, max_neighbors=12)


def simulate(mill: CentrifugalMill, particles, mu=None, eps=None, progress: bool = False) -> dict:
    """Spin up and measure: the records after spin-up (arm-frame positions, torque, power),
    the profile, its steadiness, and the mean torque [N m/m] and power [W/m]."""
    walls = shell(mill)
    cfg = config_for(mill, particles)
    n_spin, n_meas = mill.steps(mill.spin_up), mill.steps(mill.measure)
    res = run(particles, mill_params(mill, mu, eps), cfg, n_spin + n_meas, walls=walls, bodies=mill_bodies(mill),
              observe=observe, record_every=mill.record_every, grow=True, progress=progress, max_overlap=0.2)
    k = n_spin // mill.record_every
    rec = {name: np.asarray(v)[k:] for name, v in res.records.items()}
    return {"loading": mill.loading, "n_discs": int(particles.n), "profile": profile(rec["local"], mill.radius),
            "steadiness": steadiness(rec["local"]), "torque": float(rec["torque"].mean()),
            "power": float(rec["power"].mean()), "power_series": rec["power"], "t": np.asarray(res.times)[k:],
            "last": rec["local"][-1], "wall_time": res.wall_time}



CENTRIFUGAL_MILL_FILE = (
    Key("mill", "diameter", "diameter", "length", "cm", "cylinder diameter"),
    Key("mill", "path_diameter", "path_diameter", "length", "cm", "diameter of the cylinder's centre's path"),
    Key("mill", "rpm", "rpm", "number", "", "arm speed [rpm]"),
    Key("mill", "spin_ratio", "spin_ratio", "number", "", "the cylinder's spin over the arm's, in the arm frame"),
    Key("mill", "lifters", "lifters", "count", "", "flat lifters"),
    Key("mill", "lifter_height", "lifter_height", "length", "mm", "lifter height"),
    Key("mill", "lifter_width", "lifter_width", "length", "mm", "lifter width"),
    Key("charge", "loading", "loading", "number", "", "fraction of the cylinder the charge fills"),
    Key("charge", "particle_diameter", "particle_diameter", "length", "mm", "disc diameter"),
    Key("charge", "density", "density", "density", "kg/m^3", "disc density"),
    Key("contact", "mu", "mu", "number", "", "friction"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "ramp_revolutions", "ramp_revolutions", "number", "", "arm revolutions of the start-up ramp"),
    Key("run", "spin_up", "spin_up", "number", "", "arm revolutions before measuring (ramp included)"),
    Key("run", "measure", "measure", "number", "", "arm revolutions measured"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "record_every", "record_every", "count", "", "steps between records"),
)
"""The settings file of ``dem-jax run centrifugal-mill`` (:mod:`dem_jax.scenarios.files`)."""
