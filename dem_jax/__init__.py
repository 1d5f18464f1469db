"""dem-jax: a differentiable discrete element simulator of granular flow in JAX (2-D discs and
super-ellipses, 3-D spheres)."""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("dem-jax")
except PackageNotFoundError:  # a source tree that was not installed
    __version__ = "unknown"

from . import compile_options, contact, ensemble, forces, generate, io, measure, particles, walls
from .contact import ContactParams, collision_time, damping_ratio, make_params
from .errors import Diagnostics, ErrorCode, SimulationError
from .particles import Particles, Spheres, make_discs, make_spheres, make_superellipses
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
from .walls.bodies import Bodies, Cables, make_bodies, make_cables, no_bodies
from .walls.planes import Planes, box_planes, join_planes, make_planes, make_triangles, no_planes, read_mesh

__all__ = [
    "compile_options", "contact", "ensemble", "forces", "generate", "io", "measure", "particles", "walls", "Bodies", "Cables", "make_bodies", "make_cables", "no_bodies", "join_walls",
    "Contacts", "ContactParams", "Diagnostics", "ErrorCode", "Particles", "RunResult", "SimConfig",
    "SimState", "SimulationError", "Walls", "box_walls", "collision_time", "damping_ratio",
    "init_state", "make_config", "make_discs", "make_superellipses", "make_params", "make_walls", "no_walls",
    "rebuild_state", "resize", "rollout", "run", "shortest_collision_time", "stable_timestep",
    "validate_all", "Spheres", "make_spheres", "Planes", "box_planes", "join_planes", "make_planes", "make_triangles", "no_planes", "read_mesh",
]
