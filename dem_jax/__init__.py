"""dem-jax: a differentiable 2-D discrete element simulator of granular flow in JAX."""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("dem-jax")
except PackageNotFoundError:  # a source tree that was not installed
    __version__ = "unknown"

from . import (
    bodies,
    checkpoint,
    compile_options,
    contact,
    ensemble,
    fits,
    forces,
    generate,
    geometry,
    measure,
    particles,
    shapes,
    stats,
    trajectory,
)
from .bodies import Bodies, Cables, make_bodies, make_cables, no_bodies
from .contact import ContactParams, collision_time, damping_ratio, make_params
from .errors import Diagnostics, ErrorCode, SimulationError
from .particles import Particles, make_discs, make_superellipses
from .simulate import RunResult, init_state, rebuild_state, resize, rollout, run
from .state import (
    Contacts,
    SimConfig,
    SimState,
    Walls,
    box_walls,
    join_walls,
    make_config,
    make_walls,
    no_walls,
)
from .timestep import shortest_collision_time, stable_timestep
from .validate import validate_all

__all__ = [
    "bodies", "checkpoint", "compile_options", "contact", "ensemble", "fits", "forces", "generate", "geometry", "measure", "particles", "shapes", "stats", "trajectory", "Bodies", "Cables", "make_bodies", "make_cables", "no_bodies", "join_walls",
    "Contacts", "ContactParams", "Diagnostics", "ErrorCode", "Particles", "RunResult", "SimConfig",
    "SimState", "SimulationError", "Walls", "box_walls", "collision_time", "damping_ratio",
    "init_state", "make_config", "make_discs", "make_superellipses", "make_params", "make_walls", "no_walls",
    "rebuild_state", "resize", "rollout", "run", "shortest_collision_time", "stable_timestep",
    "validate_all",
]
