"""The registry of calibration experiments (``dem-jax calibrate NAME``; the API's
:func:`calibration.job.run_job`): each an :class:`~calibration.model.Experiment` defined
beside its model. :func:`register` adds one of a user's own to the API (the command line
knows the shipped ones)."""

from __future__ import annotations

from .model import Experiment
from .shear import SHEAR_CELL_3D, SHEAR_TESTER
from .vibrated_bed import EXPERIMENT as VIBRATED_BED

_REGISTRY = [SHEAR_TESTER, SHEAR_CELL_3D, VIBRATED_BED]
NAMES = tuple(dict.fromkeys(e.name for e in _REGISTRY))  # the shipped ones


def register(experiment: Experiment) -> Experiment:
    """Add ``experiment`` (its name and dim not yet taken); returns it."""
    if any(e.name == experiment.name and e.dim == experiment.dim for e in _REGISTRY):
        raise ValueError(f"an experiment {experiment.name!r} in {experiment.dim}-D is already registered")
    _REGISTRY.append(experiment)
    return experiment


def names() -> tuple:
    """The registered experiments' names."""
    return tuple(dict.fromkeys(e.name for e in _REGISTRY))


def get(name: str, dim: int = 2) -> Experiment:
    """The experiment ``name`` in ``dim`` dimensions; ValueError naming those there are."""
    for e in _REGISTRY:
        if e.name == name and e.dim == dim:
            return e
    if name not in names():
        raise ValueError(f"unknown experiment {name!r}; the experiments are {list(names())}")
    dims = sorted(e.dim for e in _REGISTRY if e.name == name)
    raise ValueError(f"{name} has no {dim}-D version (dimensions: {dims})")
