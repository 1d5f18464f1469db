"""A vibrated bed: a shaken, sparse layer of discs, a restitution-sensitive experiment.

A closed box ``width`` wide and ``height`` tall, shaken vertically as one rigid body,
y_base(t) = A sin(2 pi f t) with A = Gamma g / (2 pi f)^2 (seed, section 5 shakes a bed the
same way for segregation). A few layers' worth of discs is thrown up by the base every cycle
and dissipates what it gained in collisions, so how high and how fast it moves depends
strongly on the restitution. Outcomes (:func:`outcomes`), time-averaged over the last
``measure_cycles`` cycles (the first ``spin_up_cycles`` are discarded): the height of the
layer's centre of mass above the base's mean position in mean diameters, h/d, and the mean
squared speed of its discs, <v^2> [m^2/s^2]. Averaged over cycles and members they are smooth
in the parameters; the joint calibration uses them as the eps experiment beside the shear
tester's mu.

Measured (4 members, 30 cycles, Gamma = 10, f = 30 Hz, mu = 0.5; a throw-away script with
these settings), eps = 0.3 / 0.5 / 0.7 / 0.8:
- 12 discs (the default): h/d = 5.2 / 7.9 / 11.6 / 13.2 (+- 0.2 .. 0.9), <v^2> = 0.108 /
  0.175 / 0.312 / 0.432 (+- 2 .. 8 %): rising all the way.
- 40 discs: h/d = 4.81 / 4.17 / 4.93 / 6.12 and <v^2> = 0.069 / 0.052 / 0.078 / 0.120: a
  minimum near eps = 0.5 (below it the dense layer collapses and bounces as a block), so two
  eps give the same outcome: a joint fit started at eps = 0.45 converged to 0.33 instead of
  0.7. Keep the layer sparse.

Scalings: 2-D discs of 2.0-2.4 mm, kn = 1e6 N/m per metre (the whole layer lands on the base
at ~0.3 m/s; a softer spring lets it sink into the base), 20 steps per collision.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from .. import generate, measure
from ..contact import ContactParams, collision_time, make_params
from ..state import SimConfig, SimState, box_walls, make_config
from ..walls.bodies import make_bodies

G = 9.81


@dataclasses.dataclass(frozen=True)
class VibratedBed:
    width: float = 0.03
    n_discs: int = 12
    d_min: float = 2.0e-3
    d_max: float = 2.4e-3
    density: float = 2500.0
    gamma: float = 10.0  # peak base acceleration / g
    frequency: float = 30.0  # [Hz]
    mu: float = 0.5
    eps: float = 0.7
    kn: float = 1e6
    steps_per_collision: int = 20
    rebuild_every: int = 10
    spin_up_cycles: int = 10
    measure_cycles: int = 20
    records_per_cycle: int = 10

    def __post_init__(self):
        bad = [k for k in ("width", "d_min", "density", "gamma", "frequency", "kn") if not getattr(self, k) > 0]
        if not self.d_max >= self.d_min:
            bad.append("d_max (>= d_min)")
        if self.n_discs < 2 or self.spin_up_cycles < 0 or self.measure_cycles < 1:
            bad.append("n_discs / cycles")
        if bad:
            raise ValueError(f"VibratedBed: invalid {', '.join(bad)}")

    @property
    def amplitude(self) -> float:
        return self.gamma * G / (2 * math.pi * self.frequency) ** 2

    @property
    def d_mean(self) -> float:
        return 0.5 * (self.d_min + self.d_max)

    @property
    def dt(self) -> float:
        m = self.density * math.pi * (self.d_min / 2) ** 2
        dt = float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision
        per_cycle = 1.0 / self.frequency / dt  # a whole number of records per cycle
        unit = self.records_per_cycle * self.rebuild_every
        return 1.0 / self.frequency / (math.ceil(per_cycle / unit) * unit)

    @property
    def record_every(self) -> int:
        return int(round(1.0 / self.frequency / self.dt)) // self.records_per_cycle

    @property
    def n_steps(self) -> int:
        return (self.spin_up_cycles + self.measure_cycles) * self.records_per_cycle * self.record_every

    @property
    def height(self) -> float:
        """[m] the box's height: its lid stops the rare disc a strong kick would throw out
        (h/d reaches ~13 at eps = 0.8; the lid is 40 mean diameters or more up)."""
        layer = self.n_discs * self.d_mean**2 / (0.6 * self.width)
        return max(40 * self.d_mean, 6 * layer + 20 * self.amplitude)


def bed_params(bed: VibratedBed, mu=None, eps=None, dtype=None) -> ContactParams:
    mu = bed.mu if mu is None else mu
    eps = bed.eps if eps is None else eps
    return make_params(kn=bed.kn, mu=mu, eps=eps, mu_wall=mu, eps_wall=eps, dtype=dtype)


def bed_walls(bed: VibratedBed, dtype=None):
    """(walls, bodies): the closed box as body 0, shaken vertically."""
    walls = box_walls((0.0, 0.0), (bed.width, bed.height), body=0, dtype=dtype)
    bodies = make_bodies([[0.0, 0.0]], vib_amp=[[0.0, bed.amplitude]], vib_freq=[bed.frequency], dtype=dtype)
    return walls, bodies


def prepare(bed: VibratedBed, key, dtype=None):
    """A loose random fill of the lower third of the box (the shaking does the rest)."""
    gap = 0.25 * bed.d_min
    poly = [(gap, gap), (bed.width - gap, gap), (bed.width - gap, bed.height / 3), (gap, bed.height / 3)]
    sizes = generate.uniform(bed.d_min, bed.d_max) if bed.d_max > bed.d_min else generate.constant(bed.d_min)
    return generate.fill_polygon(key, poly, [generate.Subgroup(sizes, density=bed.density)], count=bed.n_discs,
                                 dtype=dtype)


def config_for(bed: VibratedBed, particles, walls) -> SimConfig:
    """A fixed rebuild schedule (ensembles) with a skin of half the smallest diameter: a
    particle may move at up to 0.25 d_min / (rebuild_every dt) = 5 m/s, ten times the base's
    peak speed."""
    a = bed.amplitude
    cfg = make_config(particles, bed.dt, (-0.1 * bed.width, -2 * a - bed.d_max), (1.1 * bed.width, bed.height + 2 * a + bed.d_max),
                      walls=walls, skin=0.5 * bed.d_min, rebuild="fixed", rebuild_every=bed.rebuild_every)
    return cfg.replace(cell_size=bed.d_max + cfg.skin)


def observe(state: SimState, params) -> jnp.ndarray:
    """(2,): the height [m] of the layer's centre of mass above the base's mean position, and
    the mean squared speed [m^2/s^2] of its discs."""
    p = state.particles
    v2 = jnp.sum(jnp.where(p.active, jnp.sum(p.vel**2, axis=1), 0.0)) / jnp.sum(p.active)
    return jnp.stack([measure.centroid(state, p.active)[1], v2])


def outcomes(bed: VibratedBed, records) -> jnp.ndarray:
    """(..., 2): (h/d, <v^2>) averaged over the measured cycles of records (..., R, 2)."""
    k = bed.spin_up_cycles * bed.records_per_cycle
    mean = jnp.mean(records[..., k:, :], axis=-2)
    return jnp.stack([mean[..., 0] / bed.d_mean, mean[..., 1]], axis=-1)
