"""Checkpoint and resume: the whole simulation state in one HDF5 file (h5py).

A checkpoint holds every leaf of the :class:`~dem_jax.state.SimState` pytree (particles:
discs, super-ellipses or spheres; contact slots with their tangential springs; walls: segments,
or planes and triangles; bodies with their free degrees of freedom; the last forces, the step
counter, the diagnostics) at full precision, the static :class:`~dem_jax.state.SimConfig` as
JSON, and optionally the contact parameters. Resuming from it
gives the same run, bit for bit, as never stopping (tests/test_checkpoint.py).

Layout: one group per dataclass (attribute ``class`` names it), one dataset per array leaf,
root attributes ``format = "dem-jax checkpoint"``, ``version``, ``config`` (JSON). The file is
written to a temporary name and renamed (dem_jax.io.atomic_path): a run killed while writing
leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import json

import jax.numpy as jnp
import numpy as np

from ..contact import get_model, model_names
from ..errors import Diagnostics
from ..particles import Particles
from ..particles.spheres import Spheres
from ..state import Contacts, SimConfig, SimState, Walls
from ..walls.bodies import Bodies, Cables, no_cables
from ..walls.planes import Planes
from .files import atomic_path

FORMAT, VERSION = "dem-jax checkpoint", 5  # 2: particles carry their shape; 3: bodies free DOFs and cables;
# 4: 3-D states (spheres, planes and triangles) and the bodies' turn axis; 5: the 3-D pair list
CLASSES = {c.__name__: c for c in (SimState, Particles, Spheres, Contacts, Walls, Planes, Bodies, Cables, Diagnostics)}


def _classes() -> dict:
    """The pytree classes a checkpoint may hold: the state's, and every registered contact
    model's parameters (and the pytrees nested in them)."""
    out = dict(CLASSES)
    for name in model_names():
        out[get_model(name).params_type.__name__] = get_model(name).params_type
    return out


def _write(group, obj) -> None:
    group.attrs["class"] = type(obj).__name__
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.metadata.get("static"):
            group.attrs[f.name] = value
        elif type(value).__name__ in _classes():
            _write(group.create_group(f.name), value)
        else:
            group.create_dataset(f.name, data=np.asarray(value))


def _read(group):
    name = group.attrs["class"]
    classes = _classes()
    if name not in classes:
        raise ValueError(f"checkpoint: unknown class {name!r} in group {group.name}")
    cls = classes[name]
    kw = {}
    if cls is Particles and "semi_axes" not in group:  # a version-1 file: discs
        r = jnp.asarray(group["radius"][()])
        kw = dict(semi_axes=jnp.stack([r, r], axis=1), sharpness=jnp.full_like(r, 2.0))
    if cls is Bodies and "cables" not in group:  # a version-2 file: no free DOFs, no cables
        m = jnp.asarray(group["mass"][()])
        z = jnp.zeros((m.shape[0], 3), m.dtype)
        kw = dict(free=z, inertia=jnp.zeros_like(m), q=z, q_dot=z, q_acc=z, cables=no_cables(m.dtype))
    if cls is Bodies and "turn_axis" not in group:  # a version-3 file: bodies turn about z
        kw["turn_axis"] = jnp.tile(jnp.asarray([0.0, 0.0, 1.0], group["mass"].dtype), (group["mass"].shape[0], 1))
    if cls is Contacts and "pair_i" not in group:  # a version-4 file: 3-D springs in the (N, K) slots
        spheres = group.parent["particles"].attrs["class"] == "Spheres"
        kw = _pairs_from_slots(np.asarray(group["nbr_idx"][()]), np.asarray(group["nbr_xi"][()]), spheres)
    if cls is Diagnostics and "max_pairs" not in group:
        kw["max_pairs"] = jnp.zeros((), jnp.int32)
    for f in dataclasses.fields(cls):
        if f.metadata.get("static"):
            if f.name in group.attrs:
                kw[f.name] = str(group.attrs[f.name])
            continue
        if f.name in kw:
            continue
        if f.name not in group:
            raise ValueError(f"checkpoint: {group.name}/{f.name} is missing (a file from another version of dem-jax?)")
        item = group[f.name]
        kw[f.name] = _read(item) if "class" in item.attrs else jnp.asarray(item[()])
    if cls is Planes and "kind" not in group.attrs:
        kw["kind"] = "mesh" if bool(np.any(np.asarray(kw["bounded"]))) else "planes"
    return cls(**kw)


def _pairs_from_slots(idx, xi, spheres: bool) -> dict:
    """The pair list of (N, K) slots ``idx`` whose histories ``xi`` sit in both rows: in 2-D
    none (the slots keep them); for spheres each pair i < j once, its history from row i."""
    n, k = idx.shape
    if not spheres:
        h = xi.shape[2:]
        return dict(pair_i=jnp.zeros((0,), jnp.int32), pair_j=jnp.zeros((0,), jnp.int32),
                    pair_xi=jnp.zeros((0,) + h, xi.dtype))
    rows = np.repeat(np.arange(n), k).reshape(n, k)
    upper = (idx < n) & (idx > rows)
    return dict(pair_i=jnp.asarray(rows[upper], jnp.int32), pair_j=jnp.asarray(idx[upper], jnp.int32),
                pair_xi=jnp.asarray(xi[upper]), nbr_xi=jnp.zeros((n, 0) + xi.shape[2:], xi.dtype))


def save_checkpoint(path, state: SimState, config: SimConfig, params=None) -> None:
    """Write ``state`` (and ``config``, ``params``) to ``path`` atomically."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["version"] = VERSION
            f.attrs["config"] = json.dumps(dataclasses.asdict(config))
            _write(f.create_group("state"), state)
            if params is not None:
                _write(f.create_group("params"), params)


def load_checkpoint(path):
    """Read a checkpoint: returns (state, config, params or None).

    Raises ValueError naming the file for anything that is not a dem-jax checkpoint."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ValueError(f"{path}: not a readable HDF5 checkpoint ({e})") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path}: not a dem-jax checkpoint (format attribute {f.attrs.get('format')!r})")
        if int(f.attrs["version"]) > VERSION:
            raise ValueError(f"{path}: checkpoint version {int(f.attrs['version'])} is newer than this dem-jax ({VERSION})")
        cfg = json.loads(f.attrs["config"])
        cfg.pop("cell_capacity", None)  # older files: the grid cells had a capacity then
        config = SimConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})
        state = _read(f["state"])
        params = _read(f["params"]) if "params" in f else None
    return state, config, params
