"""Particle representations and their pair geometry (today: discs)."""

from .discs import (
    PairGeometry,
    Particles,
    make_discs,
    max_initial_overlap,
    max_initial_wall_overlap,
    pair_geometry,
    wall_geometry,
)

__all__ = ["PairGeometry", "Particles", "make_discs", "max_initial_overlap", "max_initial_wall_overlap", "pair_geometry", "wall_geometry"]
