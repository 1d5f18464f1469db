"""Data in and out: atomic file writes (:mod:`.files`, importable from here), H5MD
trajectories (:mod:`.trajectory`), VTK and LAMMPS-dump export (:mod:`.export`) and
checkpoints for a bit-exact resume (:mod:`.checkpoint`); those three load on first use
(``dem_jax.io.trajectory``), since the engine's modules below them write files too."""

import importlib

from .files import atomic_path, check_writable, write_json, write_text

_LAZY = ("checkpoint", "export", "trajectory")
__all__ = ["atomic_path", "check_writable", "write_json", "write_text", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
