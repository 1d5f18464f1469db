"""Boundary objects: wall segments (lines and circular arcs, their joints:
:mod:`.segments`), builders of polylines, circles and drums (:mod:`.shapes`), 3-D planes
(:mod:`.planes`) and the rigid bodies they belong to, prescribed, force-controlled or free,
with cables (:mod:`.bodies`).

The submodules load on first use (``dem_jax.walls.shapes``): the segment geometry sits
below the particles' pair geometry, the builders above the state, so this package imports
none of them itself."""

import importlib

__all__ = ["bodies", "planes", "segments", "shapes"]


def __getattr__(name):
    if name in __all__:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
