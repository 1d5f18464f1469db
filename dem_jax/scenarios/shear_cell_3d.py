"""The wall-friction shear tester in 3-D: spheres in a square box chamber on a plate.

Geometry (x along the shear, z up; lengths in m; all walls infinite planes):

    lid (body 1: plane z = h, normal -z, moves with the chamber in x, force-controlled in -z)
    chamber (body 0): the planes x = 0, x = width, y = 0, y = width, moved at the shear speed
      along +x (the y-planes slide along themselves)
    plate: the plane z = 0 (fixed, wall material 1)

The same protocol and measure as the 2-D tester (:mod:`dem_jax.scenarios.shear_tester`, seed
section 12): the chamber and lid slide along the plate at ``shear_speed`` under the load
schedule ``loads`` [N] (one load state after the other), the shear force is minus the x-force
the spheres exert on chamber and lid, and

    nu_k = < F_shear >_k / < N >_k

over the settled part of each state. Forces in N on real spheres (no depth); kn [N/m] per
sphere contact, kt = 2/7 kn; the normal stress is N / width^2.

Preparation (not differentiated): the spheres are placed on a loose jittered lattice in the
chamber and pressed by the lid under ``loads[0]`` at ``prep_mu`` friction with the chamber at
rest, for ``prep_time``; then the chamber shears the sample by ``preshear`` under the same
load (a Jenike-style pre-shear: from a sample compressed at rest the shear force needs about
a millimetre of travel to reach its plateau, after a pre-shear a tenth of that).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax.numpy as jnp
import numpy as np

from ..contact import collision_time
from ..generate import lattice_spheres
from ..simulate import run
from ..state import SimConfig, SimState, make_config
from ..walls.bodies import make_bodies
from ..walls.planes import join_planes, make_planes
from .files import Key, read_settings, settings_text
from .shear_tester import (
    LOAD_OVER_WEIGHT,
    MAX_LOAD_OVERLAP,
    SHEAR_TESTER_FILE,
    TESTER_RUN_FILE,
    LoadStages,
    TesterRun,
    contact_model,
    start_shear,
    tester_params,
)

PLATE, CHAMBER = 1, 0  # wall materials, as in 2-D


@dataclasses.dataclass(frozen=True)
class ShearCell3D(LoadStages):
    """The 3-D tester's geometry and protocol (static: changing it recompiles).

    width [m] side of the square chamber; d_min, d_max [m] sphere diameters (uniform);
    n_particles; density [kg/m^3]; loads [N] the normal force of each load state, in order;
    shear_speed [m/s]; stage_shear [m] chamber travel per load state; settle_fraction: the
    last part of each state averaged for nu; kn [N/m]; eps restitution used in preparation;
    steps_per_collision; rebuild_every [steps] (fixed schedule); record_every [steps];
    prep_mu: friction during preparation; prep_time [s]; preshear [m] chamber travel under
    loads[0] at prep_mu before the measurement (0: none); lid_mass [kg]; skin: neighbour skin
    as a fraction of d_min. mu_r: rolling friction of spheres and walls alike (contact model
    linear-rolling, its 3-D form), or None (default): the linear model.
    """

    width: float = 0.010
    d_min: float = 1.0e-3
    d_max: float = 1.5e-3
    n_particles: int = 400
    density: float = 2500.0
    loads: tuple = (4.0, 3.0, 2.0, 1.0)
    shear_speed: float = 0.1
    stage_shear: float = 0.5e-3
    settle_fraction: float = 0.5
    kn: float = 1e4
    eps: float = 0.5
    steps_per_collision: int = 20
    rebuild_every: int = 20
    record_every: int = 10
    prep_mu: float = 0.3
    prep_time: float = 0.02
    preshear: float = 1.0e-3
    lid_mass: float = 1e-3
    skin: float = 0.3
    mu_r: Optional[float] = None

    dim = 3
    round = True  # spheres (the 2-D tester's name for "no shape")

    def __post_init__(self):
        checks = {
            "width": self.width > 2 * self.d_max, "d_min": 0 < self.d_min <= self.d_max,
            "n_particles": self.n_particles >= 10, "density": self.density > 0, "shear_speed": self.shear_speed > 0,
            "stage_shear": self.stage_shear > 0, "settle_fraction": 0 < self.settle_fraction <= 1,
            "kn": self.kn > 0, "eps": 0 < self.eps <= 1, "steps_per_collision": self.steps_per_collision >= 10,
            "rebuild_every": self.rebuild_every >= 1, "record_every": self.record_every >= 1,
            "prep_mu": self.prep_mu >= 0, "prep_time": self.prep_time > 0, "preshear": self.preshear >= 0,
            "lid_mass": self.lid_mass > 0, "mu_r": self.mu_r is None or self.mu_r >= 0,
            "skin": 0 < self.skin <= 1, "loads": len(self.loads) >= 1 and all(v > 0 for v in self.loads),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"ShearCell3D: invalid {', '.join(f'{k}={getattr(self, k)!r}' for k in bad)}")
        self._check_loads("cell")

    @property
    def mean_volume(self) -> float:
        """[m^3] mean volume of spheres with diameters uniform in d_min .. d_max."""
        a, b = self.d_min, self.d_max
        return np.pi / 6 * (a + b) * (a * a + b * b) / 4  # <d^3> = (b^4 - a^4) / (4 (b - a))

    @property
    def sample_weight(self) -> float:
        """[N]"""
        return self.n_particles * self.mean_volume * self.density * 9.81

    @property
    def load_range(self) -> tuple[float, float]:
        """[N] the loads the cell measures: at least LOAD_OVER_WEIGHT sample weights, at most
        the load whose mean contact overlap (the load over the columns of spheres under the
        lid, over kn) is MAX_LOAD_OVERLAP of d_min."""
        columns = (self.width / (0.5 * (self.d_min + self.d_max))) ** 2
        return LOAD_OVER_WEIGHT * self.sample_weight, MAX_LOAD_OVERLAP * columns * self.kn * self.d_min

    @property
    def pitch(self) -> float:
        """[m] the preparation lattice's pitch."""
        return 1.02 * self.d_max

    @property
    def fill_height(self) -> float:
        """[m] height of the preparation lattice."""
        per_row = int(self.width // self.pitch)
        return math.ceil(self.n_particles / per_row**2) * self.pitch

    @property
    def dt(self) -> float:
        m_min = self.density * np.pi / 6 * self.d_min**3
        return float(collision_time(self.kn, m_min / 2, self.eps)) / self.steps_per_collision

SHEAR_CELL_3D_FILE = (
    Key("chamber", "width", "width", "length", "mm", "side of the square chamber"),
    Key("chamber", "lid_mass", "lid_mass", "mass", "g", "mass of the load-carrying lid"),
    Key("particles", "count", "n_particles", "count", "", "spheres in the sample"),
    Key("particles", "d_min", "d_min", "length", "mm", "smallest diameter"),
    Key("particles", "d_max", "d_max", "length", "mm", "largest diameter (uniform in between)"),
    Key("particles", "density", "density", "density", "kg/m^3", "solid density"),
) + tuple(k for k in SHEAR_TESTER_FILE if k.section in ("contact", "protocol", "numerics")
          and k.field != "prep_mu") + (
    Key("protocol", "preshear", "preshear", "length", "mm", "chamber travel under the first load before measuring"),
    Key("protocol", "prep_mu", "prep_mu", "number", "", "friction while the sample is compressed and pre-sheared"),
)
"""The keys of the 3-D cell (``dem-jax calibrate shear-tester --dim 3 --config``)."""

CELL_RUN_FILE = tuple(k._replace(field="tester." + k.field) for k in SHEAR_CELL_3D_FILE) + tuple(
    k for k in TESTER_RUN_FILE if k.section == "run")
"""The settings file of ``dem-jax run shear-tester --dim 3``: the cell's keys and a [run] section
(the friction and the loads of the run; a calibration fits the friction and takes its loads
from the reference)."""


def quick_cell() -> ShearCell3D:
    """The smoke-test cell of ``calibrate --dim 3 --quick``: 150 spheres, 7 mm wide."""
    return ShearCell3D(n_particles=150, width=7e-3, stage_shear=0.3e-3, preshear=0.5e-3)


def read_run(path, base: Optional[TesterRun] = None) -> TesterRun:
    """The run of a TOML settings file (``dem-jax run shear-tester --dim 3 --config``): a
    :class:`~dem_jax.scenarios.shear_tester.TesterRun` of a 3-D cell."""
    return read_settings(path, TesterRun, CELL_RUN_FILE, TesterRun(tester=ShearCell3D()) if base is None else base)


def read_cell(path, base: ShearCell3D = ShearCell3D()) -> ShearCell3D:
    """The cell of a TOML settings file (keys left out keep ``base``'s values); a [run] section
    is read and checked, its loads kept (a calibration replaces them with the reference's)."""
    return read_run(path, TesterRun(tester=base)).tester


def cell_text(cell: ShearCell3D = ShearCell3D(), mu: float = 0.4) -> str:
    """The settings file of ``cell`` with a [run] section at friction ``mu`` (``dem-jax
    show-config shear-tester --dim 3``)."""
    return settings_text(TesterRun(tester=cell, mu=mu), CELL_RUN_FILE,
                         "dem-jax 3-D shear cell ([run] is for `dem-jax run`; a calibration fits mu and takes "
                         "the loads from the reference)")


def _geometry(cell: ShearCell3D):
    """(planes, bodies, domain_lo, domain_hi) with the chamber and lid at rest."""
    w, h = cell.width, cell.fill_height
    travel = cell.shear_speed * cell.dt * cell.n_steps + cell.preshear
    plate = make_planes([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], material=PLATE)
    chamber = make_planes([[0.0, 0, 0], [w, 0, 0], [0, 0.0, 0], [0, w, 0]],
                          [[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]], material=CHAMBER, body=0)
    lid_z = h + 0.5 * cell.d_max
    lid = make_planes([[0.0, 0.0, lid_z]], [[0.0, 0.0, -1.0]], material=CHAMBER, body=1)
    # Lid: critically damped on the bed (stiffness ~ kn * columns / layers).
    columns = (w / cell.d_max) ** 2
    layers = max(1.0, 0.6 * h / cell.d_max)
    servo_c = 2.0 * math.sqrt(cell.kn * columns / layers * cell.lid_mass)
    bodies = make_bodies([[w / 2, w / 2, lid_z / 2], [w / 2, w / 2, lid_z]], axis=[[0.0, 0, 0], [0, 0, -1.0]],
                         mass=[1.0, cell.lid_mass], load_times=[[0.0], [0.0]], load_values=[[0.0], [cell.loads[0]]],
                         servo_c=[0.0, servo_c])
    margin = 2 * cell.d_max
    lo = (-margin, -margin, -margin)
    hi = (w + travel + margin, w + margin, lid_z + 2 * margin)
    return join_planes(plate, chamber, lid), bodies, lo, hi


def _config(cell: ShearCell3D, particles, lo, hi, rebuild: str) -> SimConfig:
    """Capacities from the cell alone, so that every sample shares one config."""
    skin = cell.skin * cell.d_min
    # spheres within reach of the plate, lid and four sides (two close-packed layers each)
    area = 2 * cell.width**2 + 4 * cell.width * cell.fill_height
    wall_pairs = int(2 * area / cell.d_min**2) + 64
    config = make_config(particles, cell.dt, lo, hi, skin=skin, rebuild=rebuild, rebuild_every=cell.rebuild_every,
                         max_neighbors=16, max_wall_contacts=wall_pairs, contact_model=contact_model(cell))
    return config.replace(cell_size=cell.d_max + skin)


def prepare(cell: ShearCell3D, key, progress: bool = False) -> tuple[SimState, SimConfig]:
    """Place and compress one sample under loads[0] (chamber at rest). Host-side, not traced.

    Returns the compressed state (step reset to 0, chamber and lid set moving) and the config
    of the shear run (rebuild="fixed"). The particle set is decided by ``key``.
    """
    planes, bodies, lo, hi = _geometry(cell)
    spheres = lattice_spheres(key, cell.n_particles, (0.0, 0.0, 0.0), cell.width, cell.d_min, cell.d_max,
                              density=cell.density, pitch=cell.pitch)
    params = tester_params(cell, mu=cell.prep_mu)
    config = _config(cell, spheres, lo, hi, "adaptive")
    n_prep = int(math.ceil(cell.prep_time / cell.dt / 100)) * 100
    # The lid closes in on the loose lattice at 1/5 of its critical damping (five times the
    # speed), then rests critically damped for the last fifth of the time.
    critical = bodies.servo_c
    n_last = max(100, n_prep // 5)
    res = run(spheres, params, config, n_prep - n_last, walls=planes, bodies=bodies.replace(servo_c=0.2 * critical),
              grow=True, progress=progress)
    state = res.state.replace(bodies=res.state.bodies.replace(servo_c=critical))
    res = run(state, params, res.config, n_last, grow=True, progress=progress)
    lid_speed = abs(float(res.state.bodies.s_dot[1]))
    if lid_speed > 0.05 * cell.shear_speed:
        raise ValueError(f"ShearCell3D: the sample has not settled after prep_time={cell.prep_time} s (lid still "
                         f"moving at {lid_speed:.3g} m/s); increase prep_time")
    state, config = res.state, res.config
    if cell.preshear > 0:
        state, config = _preshear(cell, state, params, config, progress)
    return start_shear(cell, state), config.replace(rebuild="fixed")


def _preshear(cell: ShearCell3D, state: SimState, params, config: SimConfig, progress: bool):
    """Shear the compressed sample by ``cell.preshear`` under loads[0]; the chamber and lid then
    rest where the pre-shear left them (their reference poses moved there)."""
    b = state.bodies
    v = b.vel.at[:, 0].set(cell.shear_speed)
    state = state.replace(bodies=b.replace(vel=v, v_ref=b.v_ref + v), step=state.step * 0)
    n = int(math.ceil(cell.preshear / cell.shear_speed / cell.dt))
    res = run(state, params, config, n, grow=True, progress=progress)
    b, planes = res.state.bodies, res.state.walls
    shift = v * (n * cell.dt)
    moving = (planes.body >= 0)[:, None]
    planes = planes.replace(point0=planes.point0 + jnp.where(moving, shift[jnp.maximum(planes.body, 0)], 0.0))
    b = b.replace(ref0=b.ref0 + shift, vel=b.vel * 0, v_ref=b.v_ref - v)
    return res.state.replace(bodies=b, walls=planes, step=res.state.step * 0), res.config
