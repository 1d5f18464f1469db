"""Size and density separation by vibration (seed, section 7, Figs 16-17).

A closed box ``width`` wide, shaken vertically as one rigid body, y_box(t) = A sin(2 pi f t)
(``amplitude`` A and ``frequency`` f are traced body parameters: a sweep over them shares one
compiled program). Two binary mixtures, species a and b:

- ``ShakenBox.size_case()``: large discs (a, seed: 8 cm) in a hexagonal bed on the floor, small
  ones (b, 2 cm) poured on top and settled; 80 s of shaking. The large rise.
- ``ShakenBox.density_case()``: discs of one size (seed: 3 cm), heavy (a, 3600 kg/m^3) and light
  (b, 1600 kg/m^3), randomly mixed and settled; 55 s. The heavy sink.

Outcomes, recorded once per cycle (at the same phase of the box): the seed's segregation index
(section 3.2, :func:`dem_jax.measure.segregation_index`) of the local area-weighted mean
diameter (size case) or density (density case) in square bins of ``bin_diameters`` large
diameters, 0 mixed and 1 fully segregated; and the signed separation s = (y_a - y_b) / H, the
height of species a's area centroid above species b's over the settled bed's height H (the
index cannot tell large-below-small from large-above-small; s can: the size case runs from
s < 0 to s > 0, the density case from s ~ 0 to s < 0). The segregation rate is the slope of s
against time (:func:`separation_rate`).

Our 2-D reading (the seed gives the particles, the times and the pictures, not the box or the
shaking; say it with every result): a box 0.97 m wide (twelve 8 cm discs across), four hexagonal
rows of large discs under 15 cm of small ones (46 + 376 discs); density case 0.3 m of 3 cm
discs, half heavy by number (372 discs); shaking A = 2 cm at f = 5 Hz (peak acceleration
Gamma = A (2 pi f)^2 / g = 2.0); mu = 0.5, eps = 0.5 against discs and walls; the size case's
discs 2500 kg/m^3. kn = 1e6 N/m per metre (overlaps about 5 % of the small radius under the bed at peak
acceleration); 20 steps per collision of the lightest pair.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate, measure
from ..contact import ContactParams, collision_time, make_params
from ..particles import Particles, make_discs
from ..state import SimConfig, SimState, box_walls, make_config
from ..walls.bodies import make_bodies
from .files import Key

G = 9.81
SETTLED_FRACTION = 0.82
KINDS = ("size", "density")


@dataclasses.dataclass(frozen=True)
class ShakenBox:
    """The box, the mixture, the shaking and the run plan (SI units, masses per metre of depth;
    defaults: the size case, our reading of the seed, see the module doc)."""

    kind: str = "size"
    width: float = 0.97
    d_a: float = 0.08  # species a: large (size case) or heavy (density case)
    d_b: float = 0.02
    rho_a: float = 2500.0
    rho_b: float = 2500.0
    rows_a: int = 4  # size case: hexagonal rows of species a on the floor
    depth_b: float = 0.15  # size case: settled depth of species b above them [m]
    bed_depth: float = 0.3  # density case: settled depth of the mixture [m]
    fraction_a: float = 0.5  # density case: species a's share by number
    amplitude: float = 0.02  # [m]
    frequency: float = 5.0  # [Hz]
    mu: float = 0.5
    eps: float = 0.5
    kn: float = 1e6
    steps_per_collision: int = 20
    duration: float = 80.0  # [s] of shaking
    rebuild_every: int = 10
    bin_diameters: float = 1.5  # index bins, in diameters of the larger species
    height: Optional[float] = None  # [m] inside height of the box; default: the bed and its throw

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"ShakenBox.kind must be one of {KINDS}; got {self.kind!r}")
        bad = [k for k in ("width", "d_a", "d_b", "rho_a", "rho_b", "depth_b", "bed_depth", "amplitude", "frequency",
                           "kn", "duration", "bin_diameters") if not getattr(self, k) > 0]
        if not 0 < self.fraction_a < 1:
            bad.append("fraction_a (in (0, 1))")
        if self.rows_a < 1 or self.rebuild_every < 1 or self.steps_per_collision < 20:
            bad.append("rows_a / rebuild_every (>= 1) / steps_per_collision (>= 20, the stable rule)")
        if not self.mu >= 0 or not 0 < self.eps <= 1:
            bad.append("mu (>= 0) / eps (in (0, 1])")
        if bad:
            raise ValueError(f"ShakenBox: invalid {', '.join(bad)}")
        if self.width < 3 * max(self.d_a, self.d_b):
            raise ValueError(f"ShakenBox: width={self.width} m holds fewer than 3 of the larger discs")
        if self.height is not None and self.height < self.bed_height + self.throw:
            raise ValueError(
                f"ShakenBox: the shaking (amplitude={self.amplitude} m, frequency={self.frequency} Hz) throws discs "
                f"up to about {self.throw:.3f} m above the {self.bed_height:.3f} m bed, out of a box of height="
                f"{self.height} m: lower the amplitude or the frequency, or make the box at least "
                f"{self.bed_height + self.throw:.3f} m tall (or leave height unset)")

    @classmethod
    def size_case(cls, **kw) -> "ShakenBox":
        """The seed's Fig. 16: 8 cm discs in a hexagonal bed below 2 cm ones, 80 s."""
        return cls(**{"kind": "size", **kw})

    @classmethod
    def density_case(cls, **kw) -> "ShakenBox":
        """The seed's Fig. 17: 3 cm discs of 3600 and 1600 kg/m^3, mixed, 55 s."""
        base = dict(kind="density", d_a=0.03, d_b=0.03, rho_a=3600.0, rho_b=1600.0, duration=55.0, bin_diameters=3.0)
        return cls(**{**base, **kw})

    # ---- derived --------------------------------------------------------------------------

    @property
    def gamma(self) -> float:
        """Peak box acceleration over g."""
        return self.amplitude * (2 * math.pi * self.frequency) ** 2 / G

    @property
    def throw(self) -> float:
        """[m] headroom kept above the bed: three times the ballistic rise at the box's peak
        speed (repeated bounces can add up), and four amplitudes."""
        v = self.amplitude * 2 * math.pi * self.frequency
        return 3 * v * v / (2 * G) + 4 * self.amplitude

    @property
    def per_row(self) -> int:
        return int(math.floor(self.width / self.d_a))

    @property
    def counts(self) -> tuple:
        """(n_a, n_b)."""
        if self.kind == "size":
            n_a = sum(self.per_row - (r % 2) for r in range(self.rows_a))
            n_b = int(round(self.width * self.depth_b * SETTLED_FRACTION / (math.pi / 4 * self.d_b**2)))
            return n_a, n_b
        n = int(round(self.width * self.bed_depth * SETTLED_FRACTION / (math.pi / 4 * self.d_a**2)))
        n_a = int(round(self.fraction_a * n))
        return n_a, n - n_a

    @property
    def bed_height(self) -> float:
        """[m] the settled bed's expected height."""
        if self.kind == "size":
            return self.d_a * (1 + (self.rows_a - 1) * math.sqrt(3) / 2) + self.depth_b
        return self.bed_depth

    @property
    def box_height(self) -> float:
        return self.height if self.height is not None else self.bed_height + self.throw

    @property
    def dt(self) -> float:
        """[s] at most t_c / steps_per_collision of the lightest pair, shortened so that one
        cycle of the box is a whole number of rebuild blocks (records fall at one phase)."""
        m = min(self.rho_b * self.d_b**2, self.rho_a * self.d_a**2) * math.pi / 4
        dt_max = float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision
        return 1.0 / (self.frequency * self._blocks(dt_max) * self.rebuild_every)

    def _blocks(self, dt_max: float) -> int:
        return max(1, int(math.ceil(1.0 / (self.frequency * dt_max * self.rebuild_every))))

    @property
    def record_every(self) -> int:
        """Steps per record: one cycle of the box (at other frequencies of a sweep, the
        nearest whole number of rebuild blocks)."""
        return int(round(1.0 / (self.frequency * self.dt * self.rebuild_every))) * self.rebuild_every

    @property
    def n_steps(self) -> int:
        return int(math.ceil(self.duration / (self.dt * self.record_every))) * self.record_every

    def value(self, particles: Particles):
        """(N,) the property whose local mean the index measures: diameter or density."""
        if self.kind == "size":
            return 2 * particles.radius
        return particles.mass / (math.pi * particles.radius**2)

    def domain(self):
        pad = max(self.d_a, self.d_b)
        return (-pad, -2 * self.amplitude - pad), (self.width + pad, self.box_height + 2 * self.amplitude + pad)


def box_params(box: ShakenBox, mu=None, eps=None, dtype=None) -> ContactParams:
    mu = box.mu if mu is None else mu
    eps = box.eps if eps is None else eps
    return make_params(kn=box.kn, mu=mu, eps=eps, mu_wall=mu, eps_wall=eps, n_materials=2, dtype=dtype)


def shaken_walls(box: ShakenBox, amplitude=None, frequency=None, dtype=None):
    """(walls, bodies): the closed box as body 0, shaken vertically with ``amplitude`` [m] and
    ``frequency`` [Hz] (default the box's; give them to sweep without rebuilding the bed)."""
    walls = box_walls((0.0, 0.0), (box.width, box.box_height), body=0, dtype=dtype)
    A = box.amplitude if amplitude is None else amplitude
    f = box.frequency if frequency is None else frequency
    return walls, make_bodies([[0.0, 0.0]], vib_amp=[[0.0, A]], vib_freq=[f], dtype=dtype)


def _hexagonal_bed(box: ShakenBox) -> np.ndarray:
    """(n_a, 2) [m] centres of ``rows_a`` touching rows of species a on the floor, alternate
    rows shifted by half a diameter (and one disc shorter)."""
    d, n = box.d_a, box.per_row
    pitch = box.width / n  # a little more than d: the row fits between the walls
    pts = []
    for r in range(box.rows_a):
        y = 0.5 * d + r * d * math.sqrt(3) / 2 * 1.001
        xs = pitch * (np.arange(n - (r % 2)) + 0.5 + 0.5 * (r % 2))
        pts += [(x, y) for x in xs]
    return np.array(pts)


def prepare(box: ShakenBox, key, progress: bool = False, dtype=None) -> Particles:
    """The settled bed at rest in the still box (not differentiated): material 0 is species a,
    material 1 species b."""
    n_a, n_b = box.counts
    gap = 0.01 * box.d_b
    lo, hi = box.domain()
    if box.kind == "size":
        big = _hexagonal_bed(box)
        y0 = big[:, 1].max() + 0.5 * box.d_a + gap
        loose = 0.33  # the small ones poured loosely above the bed
        top = y0 + box.depth_b * SETTLED_FRACTION / loose
        poly = [(gap, y0), (box.width - gap, y0), (box.width - gap, top), (gap, top)]
        small = generate.fill_polygon(key, poly, [generate.Subgroup(generate.constant(box.d_b), density=box.rho_b)],
                                      count=n_b)
        pos = np.concatenate([big, np.asarray(small.pos)])
        radius = np.concatenate([np.full(n_a, 0.5 * box.d_a), np.full(n_b, 0.5 * box.d_b)])
        rho = np.concatenate([np.full(n_a, box.rho_a), np.full(n_b, box.rho_b)])
        mat = np.concatenate([np.zeros(n_a, int), np.ones(n_b, int)])
        loose_bed = make_discs(pos, radius, density=rho, material=mat, dtype=dtype)
    else:
        top = box.bed_depth * SETTLED_FRACTION / 0.33
        poly = [(gap, gap), (box.width - gap, gap), (box.width - gap, top), (gap, top)]
        f = n_a / (n_a + n_b)
        groups = [generate.Subgroup(generate.constant(box.d_a), fraction=f, density=box.rho_a, material=0),
                  generate.Subgroup(generate.constant(box.d_b), fraction=1 - f, density=box.rho_b, material=1)]
        loose_bed = generate.fill_polygon(key, poly, groups, count=n_a + n_b, dtype=dtype)
    # poured into a box tall enough for the loose fill; the settled bed lies well inside the real one
    tall = max(box.box_height, top + 2 * max(box.d_a, box.d_b))
    walls = box_walls((0.0, 0.0), (box.width, tall), dtype=dtype)
    return generate.settle(loose_bed, walls, box_params(box, dtype=dtype), lo, (hi[0], tall + hi[1] - box.box_height),
                           dt=box.dt, check_every=4_000, progress=progress)


def config_for(box: ShakenBox, particles: Particles) -> SimConfig:
    """A fixed rebuild schedule (ensembles, sweeps) with a skin of half the smaller diameter."""
    lo, hi = box.domain()
    walls, _ = shaken_walls(box, dtype=particles.pos.dtype)
    skin = 0.5 * min(box.d_a, box.d_b)
    return make_config(particles, box.dt, lo, hi, skin=skin, walls=walls, rebuild="fixed",
                       rebuild_every=box.rebuild_every, max_neighbors=20 if box.kind == "size" else 10,
                       max_wall_contacts=max(256, particles.n))


def make_observe(box: ShakenBox):
    """observe(state, params) -> {"index": the segregation index, "separation": s (module doc),
    "height": the bed's area centroid above the box floor [m]}."""
    lo, hi = box.domain()
    bin_size = box.bin_diameters * max(box.d_a, box.d_b)
    H = box.bed_height

    def observe(state: SimState, params) -> dict:
        p = state.particles
        area = jnp.pi * p.radius**2
        index = measure.segregation_index(p.pos, box.value(p), p.active, lo, hi, bin_size, weights=area)
        y = p.pos[:, 1] - state.bodies.ref[0, 1]  # in the box's frame
        wa = jnp.where(p.active & (p.material == 0), area, 0.0)
        wb = jnp.where(p.active & (p.material == 1), area, 0.0)
        ya, yb = jnp.sum(wa * y) / jnp.sum(wa), jnp.sum(wb * y) / jnp.sum(wb)
        height = jnp.sum((wa + wb) * y) / jnp.sum(wa + wb)
        return {"index": index, "separation": (ya - yb) / H, "height": height}

    return observe


def times(box: ShakenBox, n_records: int) -> np.ndarray:
    """(R,) [s] the record times."""
    return (np.arange(n_records) + 1) * box.record_every * box.dt


def separation_rate(t, separation, start: float = 0.0) -> float:
    """[1/s] the segregation rate: the slope of a straight line fitted to the signed
    separation s(t) from ``start`` [s] on."""
    t, s = np.asarray(t), np.asarray(separation)
    sel = t >= start
    if sel.sum() < 3:
        raise ValueError(f"separation_rate: fewer than 3 records after start={start} s")
    return float(np.polyfit(t[sel], s[sel], 1)[0])


def _check_throw(box: ShakenBox, settings) -> None:
    """Refuse an (amplitude [m], frequency [Hz]) of ``settings`` that throws discs out of the box."""
    for A, f in settings:
        probe = dataclasses.replace(box, amplitude=A, frequency=f, height=None)
        if probe.throw + box.bed_height > box.box_height:
            raise ValueError(f"ShakenBox: the setting amplitude={A} m, frequency={f} Hz throws discs up to about "
                             f"{probe.throw:.3f} m above the bed, out of the {box.box_height:.3f} m box: set "
                             f"ShakenBox.height to at least {probe.throw + box.bed_height:.3f} m, or drop the setting")


def simulate(box: ShakenBox, beds, settings=None, chunk_seconds: float = 10.0, devices=None,
             progress: bool = False, keep_final: bool = False) -> dict:
    """Shake every bed of ``beds`` at every (amplitude [m], frequency [Hz]) of ``settings``
    (default the box's own) for ``box.duration``: one vmapped program over all members (the
    beds are common random numbers across settings), run in chunks of ``chunk_seconds``.

    Returns {"t" (R,) [s], "index", "separation", "height": (S, B, R) for S settings and B beds,
    "settings" (S, 2), "config"}, and with ``keep_final`` "final": the S x B members' final
    Particles, setting by setting. Raises ValueError when a setting throws discs out of the box,
    SimulationError (naming the capacity or the failure) when a member fails."""
    from ..ensemble import run_ensemble, stack
    from ..errors import raise_failed
    from ..simulate import init_state
    from ..validate import validate_all

    settings = [(box.amplitude, box.frequency)] if settings is None else [tuple(map(float, s)) for s in settings]
    _check_throw(box, settings)
    beds = list(beds)
    dtype = beds[0].pos.dtype
    params = box_params(box, dtype=dtype)
    cfg = config_for(box, beds[0])
    states = []
    for k, (A, f) in enumerate(settings):
        walls, bodies = shaken_walls(box, A, f, dtype=dtype)
        for bed in beds:
            if k == 0:  # the settings differ only in the shaking, checked above
                validate_all(bed, walls, params, cfg, max_overlap=0.1, bodies=bodies)
            states.append(init_state(bed, walls, params, cfg, bodies))
    state, cfg = stack(states, cfg)
    observe = make_observe(box)
    unit = box.record_every
    chunk = max(1, int(round(chunk_seconds / (unit * box.dt)))) * unit
    records, done = [], 0
    while done < box.n_steps:
        n = min(chunk, box.n_steps - done)
        state, rec, flags = run_ensemble(state, params, cfg, n, observe=observe, record_every=unit, devices=devices,
                                         check=False)
        if np.any(flags):
            bad = [settings[i // len(beds)] for i in np.flatnonzero(flags)]
            raise_failed(state.diag, cfg, f"shaken box, members at (amplitude, frequency) {bad}", (done, done + n))
        records.append(jax.tree_util.tree_map(np.asarray, rec))
        done += n
        if progress:
            print(f"  shaken box ({box.kind}): {done * box.dt:.1f} of {box.n_steps * box.dt:.1f} s", flush=True)
    rec = {k: np.concatenate([r[k] for r in records], axis=1) for k in records[0]}
    shape = (len(settings), len(beds), -1)
    out = {k: v.reshape(shape) for k, v in rec.items()}
    out.update(t=times(box, out["index"].shape[-1]), settings=np.array(settings), config=cfg)
    if keep_final:
        out["final"] = [jax.tree_util.tree_map(lambda x, i=i: np.asarray(x[i]), state.particles)
                        for i in range(len(states))]
    return out


def rate_outcome(box: ShakenBox, beds, reach=(0.0, 0.0), start: float = 0.0):
    """The segregation rate as a function of the shaking, for the derivative estimators of
    :mod:`calibration.estimators`. Returns ``(outcome, members)``:

    - ``outcome(values, member) -> (rate (1,) [1/s], flags)``: the bed ``member`` shaken for
      ``box.duration`` at ``values["amplitude"]`` [m] and ``values["frequency"]`` [Hz] (traced:
      one compiled program for every setting, differentiable in both), its rate the
      least-squares slope of the signed separation s from ``start`` [s] on (as
      :func:`separation_rate`, the records once per ``box.record_every`` steps), and the run's
      ``diag.flags``;
    - ``members``: the beds (Particles), stacked along a leading member axis.

    ``reach`` (dA [m], df [Hz]): how far the estimator moves the settings from the box's own;
    every setting within it is checked against the box's headroom here, before any run."""
    from ..ensemble import stack, stack_members
    from ..simulate import init_state, rollout
    from ..validate import validate_all

    dA, df = (float(r) for r in reach)
    _check_throw(box, [(box.amplitude + dA, box.frequency + df)])
    beds = list(beds)
    dtype = beds[0].pos.dtype
    params = box_params(box, dtype=dtype)
    walls, bodies = shaken_walls(box, dtype=dtype)
    cfg = config_for(box, beds[0])
    for bed in beds:
        validate_all(bed, walls, params, cfg, max_overlap=0.1, bodies=bodies)
    _, cfg = stack([init_state(b, walls, params, cfg, bodies) for b in beds], cfg)  # capacities for every bed
    observe = make_observe(box)
    t = times(box, box.n_steps // box.record_every)
    if np.count_nonzero(t >= start) < 3:
        raise ValueError(f"rate_outcome: fewer than 3 records after start={start} s of a {box.duration} s run")
    w = jnp.asarray(t >= start, dtype)
    tc = jnp.asarray(t - t[t >= start].mean(), dtype) * w  # centred times of the fitted records

    def outcome(values, member: Particles):
        shaking = bodies.replace(vib_amp=bodies.vib_amp.at[0, 1].set(values["amplitude"]),
                                 vib_freq=bodies.vib_freq.at[0].set(values["frequency"]))
        state = init_state(member, walls, params, cfg, shaking)
        final, rec = rollout(state, params, cfg, box.n_steps, observe=observe, record_every=box.record_every)
        rate = jnp.sum(tc * rec["separation"]) / jnp.sum(tc * tc)
        return rate[None], final.diag.flags

    return outcome, stack_members(beds)


SHAKEN_BOX_FILE = (
    Key("box", "kind", "kind", "text", "", "\"size\": large discs in a bed under small ones; \"density\": a mixture"),
    Key("box", "width", "width", "length", "m", "inside width"),
    Key("box", "height", "height", "length", "m", "inside height (left out: the bed and its throw)", optional=True),
    Key("shaking", "amplitude", "amplitude", "length", "cm", "vertical amplitude"),
    Key("shaking", "frequency", "frequency", "number", "", "frequency [Hz]"),
    Key("particles", "d_a", "d_a", "length", "cm", "diameter of species a (large, or heavy)"),
    Key("particles", "d_b", "d_b", "length", "cm", "diameter of species b"),
    Key("particles", "rho_a", "rho_a", "density", "kg/m^3", "density of species a"),
    Key("particles", "rho_b", "rho_b", "density", "kg/m^3", "density of species b"),
    Key("particles", "rows_a", "rows_a", "count", "", "size case: hexagonal rows of species a on the floor"),
    Key("particles", "depth_b", "depth_b", "length", "cm", "size case: settled depth of species b above them"),
    Key("particles", "bed_depth", "bed_depth", "length", "cm", "density case: settled depth of the mixture"),
    Key("particles", "fraction_a", "fraction_a", "number", "", "density case: species a's share by number"),
    Key("contact", "mu", "mu", "number", "", "friction (particles and walls)"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "duration", "duration", "time", "s", "time shaken"),
    Key("run", "bin_diameters", "bin_diameters", "number", "", "segregation index bins, in diameters of the larger species"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "rebuild_every", "rebuild_every", "count", "", "steps between neighbour rebuilds"),
)
"""The settings file of ``dem-jax run shaken-box`` (:mod:`dem_jax.scenarios.files`)."""
