"""The vibrated bed (:mod:`dem_jax.scenarios.vibrated_bed`) as a calibration experiment: its
outcomes h/d and <v^2> at one or more shaking strengths Gamma over an ensemble of particle
sets (``dem-jax calibrate vibrated-bed``), the restitution experiment beside the shear
tester's friction.

Reference table: one row per shaking strength, ``gamma [-]`` (peak base acceleration / g),
``h_over_d [-]`` (the layer's centre-of-mass height above the base's mean position, in mean
diameters), ``v2 [m^2/s^2]`` (the discs' mean squared speed), each with its ``_sigma``.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from dem_jax.compile_options import jit_forward
from dem_jax.contact import with_mu_eps
from dem_jax.ensemble import dividing_devices, member_sharding, stack
from dem_jax.errors import raise_failed
from dem_jax.scenarios import vibrated_bed as vb
from dem_jax.scenarios.files import Key, read_settings, settings_text
from dem_jax.simulate import init_state, rollout

from .model import Evaluation, Experiment
from .reference import VIBRATED_BED_REFERENCE, Column, TableFormat
from .transforms import ParameterSpace

FORMAT = TableFormat(
    experiment="vibrated-bed test",
    condition=Column("gamma", {"-": 1.0, "1": 1.0}, "peak base acceleration / g", low=1.0,
                     why="at or below 1 the base never pulls away from the layer"),
    outcomes=(Column("h_over_d", {"-": 1.0, "1": 1.0}, "centre-of-mass height over the mean diameter", low=0.0),
              Column("v2", {"m^2/s^2": 1.0}, "mean squared speed of the discs", low=0.0)),
    row_name="shaking strength", max_rows=6,
)


@dataclasses.dataclass(frozen=True)
class BedTest:
    """The protocol: the bed (its ``gamma`` is replaced by each of ``gammas``), shaken at each
    of ``gammas`` (> 1: below, the base never pulls away from the layer) in turn, each a run of
    the whole ensemble."""

    bed: vb.VibratedBed = vb.VibratedBed()
    gammas: tuple = (6.0, 10.0, 14.0)

    def __post_init__(self):
        bad = [g for g in self.gammas if not g > 1.0]
        if not self.gammas or bad:
            raise ValueError(f"BedTest: gammas {list(self.gammas)}: need at least one, each > 1 (peak base "
                             "acceleration / g; at or below 1 the layer never leaves the base)")


BED_FILE = (
    Key("box", "width", "bed.width", "length", "mm", "inner width of the shaken box"),
    Key("particles", "count", "bed.n_discs", "count", "", "discs in the layer (keep it sparse: a dense layer "
        "bounces as a block and h/d is not monotonic in eps)"),
    Key("particles", "d_min", "bed.d_min", "length", "mm", "smallest diameter"),
    Key("particles", "d_max", "bed.d_max", "length", "mm", "largest diameter (uniform in between)"),
    Key("particles", "density", "bed.density", "density", "kg/m^3", "solid density"),
    Key("shaking", "frequency", "bed.frequency", "frequency", "Hz", "shaking frequency"),
    Key("shaking", "gammas", "gammas", "number", "", "peak base acceleration / g of each run (a calibration takes "
        "them from the reference)", many=True),
    Key("contact", "mu", "bed.mu", "number", "", "friction (fixed unless fitted)"),
    Key("contact", "eps", "bed.eps", "number", "", "restitution (fixed unless fitted)"),
    Key("contact", "kn", "bed.kn", "stiffness", "N/m", "normal stiffness"),
    Key("numerics", "steps_per_collision", "bed.steps_per_collision", "count", "", "time steps per contact duration"),
    Key("numerics", "rebuild_every", "bed.rebuild_every", "count", "", "steps between neighbour rebuilds"),
    Key("protocol", "spin_up_cycles", "bed.spin_up_cycles", "count", "", "cycles discarded before measuring"),
    Key("protocol", "measure_cycles", "bed.measure_cycles", "count", "", "cycles averaged"),
    Key("protocol", "records_per_cycle", "bed.records_per_cycle", "count", "", "samples of the outcomes per cycle"),
)


def read_bed_test(path, base: BedTest = BedTest()) -> BedTest:
    """The :class:`BedTest` of a TOML settings file (keys left out keep ``base``'s)."""
    return read_settings(path, BedTest, BED_FILE, base)


def bed_test_text(test: BedTest = BedTest()) -> str:
    """The settings file of ``test`` (``dem-jax show-config vibrated-bed``)."""
    return settings_text(test, BED_FILE, "dem-jax vibrated bed (a calibration takes gammas from the reference)")


class VibratedBedModel:
    """The vibrated bed's outcomes (h/d, <v^2> per shaking strength) over an ensemble of
    particle sets, as a calibration model: ``predict(u)`` runs every member in one vmapped,
    jitted program per strength and returns (M, 2 G), strength by strength. Fitted names
    among mu and eps (the walls' values tied to them); ``fixed`` gives the other; ``gammas``
    (default: the bed's own)."""

    def __init__(self, bed: vb.VibratedBed, keys: Sequence, space: ParameterSpace,
                 fixed: Optional[Mapping[str, float]] = None, dtype=None, gammas: Optional[Sequence[float]] = None):
        unknown = [n for n in space.names if n not in ("mu", "eps")]
        if unknown:
            raise ValueError(f"VibratedBedModel fits mu and eps only; got {unknown}")
        self.bed, self.space, self.fixed = bed, space, dict(fixed or {})
        self.gammas = tuple(float(g) for g in (gammas if gammas is not None else (bed.gamma,)))
        self.n_members, self.n_calls, self.adaptations = len(keys), 0, []
        self.keys, self.dtype = list(keys), dtype
        self._runs = [self._prepare(dataclasses.replace(bed, gamma=g)) for g in self.gammas]

    def _prepare(self, bed):
        beds = [vb.prepare(bed, k, self.dtype) for k in self.keys]
        walls, bodies = vb.bed_walls(bed, beds[0].pos.dtype)
        cfg = vb.config_for(bed, beds[0], walls)
        p0 = vb.bed_params(bed, dtype=beds[0].pos.dtype)
        states, config = stack([init_state(b, walls, p0, cfg, bodies) for b in beds], cfg)
        sharding = member_sharding(self.n_members, dividing_devices(self.n_members))  # one per core (use_cpu_cores)
        if sharding is not None:
            states = jax.device_put(states, sharding)
        return bed, states, config, p0, self._program(bed, states, config, p0)

    def _program(self, bed, states, config, p0):
        def members(u):
            v = self.all_values(self.space.to_physical(u))
            params = with_mu_eps(p0, v["mu"], v["eps"])

            def one(state):
                final, rec = rollout(state, params, config, bed.n_steps, observe=vb.observe,
                                     record_every=bed.record_every)
                return vb.outcomes(bed, rec), final.diag

            return jax.vmap(one)(states)

        return jit_forward(members)

    @property
    def tied(self) -> dict:
        return {"mu_wall": "mu", "eps_wall": "eps"}

    def all_values(self, values) -> dict:
        """mu and eps at the fitted ``values`` (the others fixed, or the bed's)."""
        return {"mu": self.bed.mu, "eps": self.bed.eps, **self.fixed, **values}

    def with_space(self, space: ParameterSpace, fixed: Optional[Mapping[str, float]] = None) -> "VibratedBedModel":
        """The same samples (no new preparation) with other fitted parameters."""
        other = object.__new__(VibratedBedModel)
        other.__dict__.update(self.__dict__)
        other.space, other.fixed, other.n_calls, other.adaptations = space, dict(fixed or {}), 0, []
        other._runs = [run[:4] + (other._program(*run[:4]),) for run in self._runs]
        return other

    def predict(self, u) -> Evaluation:
        out = []
        for bed, states, config, _, members in self._runs:
            h, diag = members(jnp.asarray(u, states.particles.pos.dtype))
            self.n_calls += self.n_members
            raise_failed(diag, config, f"vibrated bed at Gamma = {bed.gamma:g}, "
                         f"{self.space.to_physical(np.asarray(u))}")
            out.append(np.asarray(h, float))
        return Evaluation(np.asarray(u, float), np.concatenate(out, axis=1))


def _model(test: BedTest, keys, space, progress=False) -> VibratedBedModel:
    fixed = {n: getattr(test.bed, n) for n in ("mu", "eps") if n not in space.names}
    return VibratedBedModel(test.bed, keys, space, fixed=fixed, gammas=test.gammas)


def _with_reference(test: BedTest, ref) -> BedTest:
    return dataclasses.replace(test, gammas=tuple(float(g) for g in ref.conditions))


def _describe(test: BedTest) -> str:
    b = test.bed
    return (f"{b.n_discs} discs shaken at {b.frequency:g} Hz, Gamma = {', '.join(f'{g:g}' for g in test.gammas)} "
            f"({b.n_steps} steps per strength, dt = {b.dt:.3g} s)")


def _quick() -> BedTest:
    return BedTest(bed=vb.VibratedBed(spin_up_cycles=5, measure_cycles=10), gammas=(10.0,))


EXPERIMENT = Experiment(
    name="vibrated-bed", summary="a sparse layer of discs shaken vertically: h/d and <v^2> per shaking strength "
    "(the restitution experiment)", format=FORMAT, default_reference=VIBRATED_BED_REFERENCE,
    parameters=("eps", "mu"), setup=lambda quick=False: _quick() if quick else BedTest(),
    conditions=lambda test: test.gammas, with_reference=_with_reference, model=_model,
    starts=lambda name, test: {"mu": (0.2, 1.0), "eps": (0.3, 0.9)}[name], describe=_describe,
    read_config=read_bed_test, config_text=bed_test_text, setup_name="bed",
    quick_members=4,  # 2 samples' scatter at Gamma = 14 exceeds the effect of eps over 0.3 - 0.45
    units=lambda test: "h_over_d in mean diameters, v2 in m^2/s^2, gamma = peak base acceleration / g",
)
