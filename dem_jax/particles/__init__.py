"""Particle representations and their pair geometry: discs and super-ellipses (2-D), spheres (3-D).

``Particles.shape`` (static) names the representation; the functions here pass each call to
that representation's module, so the force path and the measures never ask which it is.
"""

from . import discs, spheres, superellipse
from .discs import PairGeometry, Particles, make_discs
from .spheres import Spheres, make_spheres
from .superellipse import make_superellipses

SHAPES = {"disc": discs, "superellipse": superellipse, "sphere": spheres}


def _module(particles: Particles):
    try:
        return SHAPES[particles.shape]
    except KeyError:
        raise ValueError(f"Particles.shape={particles.shape!r} is not one of {sorted(SHAPES)}") from None


def pair_geometry(pos, particles: Particles, j, mask, config) -> PairGeometry:
    """Geometry of the (N, K) neighbour slots of 2-D particles (see
    :func:`dem_jax.particles.discs.pair_geometry`); spheres take the pair list instead
    (:func:`dem_jax.particles.spheres.pair_geometry`)."""
    return _module(particles).pair_geometry(pos, particles, j, mask, config)


def wall_geometry(pos, particles: Particles, walls, pid, sid, shadowed: bool = False):
    """Geometry of the (Mw,) particle-wall slots (see :func:`dem_jax.particles.discs.wall_geometry`)."""
    return _module(particles).wall_geometry(pos, particles, walls, pid, sid, shadowed)


def max_initial_overlap(particles: Particles) -> float:
    """Largest initial pair overlap as a fraction of the pair's smaller radius (semi-minor axis)."""
    return _module(particles).max_initial_overlap(particles)


def max_initial_wall_overlap(particles: Particles, walls) -> tuple[float, int, int]:
    """(largest initial particle-wall overlap fraction, its particle, its segment)."""
    return _module(particles).max_initial_wall_overlap(particles, walls)


__all__ = ["SHAPES", "PairGeometry", "Particles", "Spheres", "make_discs", "make_spheres", "make_superellipses", "max_initial_overlap",
           "max_initial_wall_overlap", "pair_geometry", "wall_geometry"]
