"""Reference data for the shear tester: normal loads and measured effective friction.

CSV format (the shipped files are in ``calibration/data/``)::

    # quantity: effective wall friction nu = shear force / normal force
    # source: where the numbers come from
    # any_key: any value            (comment lines "# key: value" become metadata)
    normal_force [N],nu [-],nu_sigma [-]
    400,0.51,0.03
    300,0.54,0.03

Columns (any order; units in square brackets are required):
  normal_force  [N] or [kN]: the normal force of each load state, in the order applied
                (strictly decreasing: the tester steps the load down);
  nu            [-]: the measured shear force / normal force;
  nu_sigma      [-]: its standard uncertainty (> 0), used to weight the loss.

HDF5 format: datasets ``normal_force``, ``nu``, ``nu_sigma`` (1-D, same length) with a
``units`` attribute each (as above); root attributes become metadata.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
from pathlib import Path

import numpy as np

from dem_jax.io import atomic_path

COLUMNS = {"normal_force": {"N": 1.0, "kN": 1000.0}, "nu": {"-": 1.0, "1": 1.0}, "nu_sigma": {"-": 1.0, "1": 1.0}}
DATA_DIR = Path(__file__).parent / "data"
SEED_REFERENCE = DATA_DIR / "shear_seed.csv"
SYNTHETIC_REFERENCE = DATA_DIR / "shear_synthetic.csv"  # mu = 0.7, 96 particle sets
SYNTHETIC_REFERENCE_MU09 = DATA_DIR / "shear_synthetic_mu09.csv"  # mu = 0.9, 144 sets: nu is steeper there
SYNTHETIC_REFERENCE_3D = DATA_DIR / "shear_synthetic_3d.csv"  # the 3-D cell at mu = 0.4, 24 sets


MAX_LOAD_STATES = 20  # rows of a reference: one load state each


class ReferenceError(ValueError):
    """A reference file that cannot be used; the message names the file and the fix."""


@dataclasses.dataclass(frozen=True)
class ReferenceData:
    """loads (L,) [N] in the order applied; nu (L,) [-]; sigma (L,) [-]; meta: str -> str."""

    loads: tuple
    nu: np.ndarray
    sigma: np.ndarray
    meta: dict
    path: str = ""

    def __post_init__(self):
        _check(self.path or "<ReferenceData>", np.asarray(self.loads, float), self.nu, self.sigma)


def _check(where, loads, nu, sigma):
    n = len(loads)
    if n == 0:
        raise ReferenceError(f"{where}: no data rows")
    if n > MAX_LOAD_STATES:
        raise ReferenceError(f"{where}: {n} data rows; a shear test has at most {MAX_LOAD_STATES} load states "
                             "(each row is one, and each costs a shear stage of the simulation)")
    if not (len(nu) == len(sigma) == n):
        raise ReferenceError(f"{where}: normal_force, nu and nu_sigma must have the same length")
    for name, col in (("normal_force", loads), ("nu", nu), ("nu_sigma", sigma)):
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise ReferenceError(f"{where}: {name} is NaN or infinite in data row(s) {(bad + 1).tolist()}")
    if np.any(loads <= 0):
        raise ReferenceError(f"{where}: normal_force must be > 0; got {loads.tolist()}")
    if n > 1 and np.any(np.diff(loads) >= 0):
        raise ReferenceError(
            f"{where}: normal_force must be strictly decreasing in the order applied (the tester steps the "
            f"load down); got {loads.tolist()}"
        )
    if np.any(nu < 0) or np.any(nu > 5):
        raise ReferenceError(f"{where}: nu must lie in [0, 5]; got {nu.tolist()}")
    if np.any(sigma <= 0):
        raise ReferenceError(f"{where}: nu_sigma must be > 0 (a standard uncertainty); got {sigma.tolist()}")


def _parse_header(where, header):
    """'name [unit]' -> {name: (index, scale)}."""
    cols = {}
    for i, h in enumerate(header):
        h = h.strip()
        if "[" not in h or not h.endswith("]"):
            raise ReferenceError(f"{where}: column {h!r} has no unit; write it as 'name [unit]', e.g. 'normal_force [N]'")
        name, unit = h[: h.index("[")].strip(), h[h.index("[") + 1 : -1].strip()
        if name not in COLUMNS:
            continue  # extra columns are allowed and ignored
        if unit not in COLUMNS[name]:
            raise ReferenceError(f"{where}: column {name!r} has unit [{unit}]; allowed: {sorted(COLUMNS[name])}")
        cols[name] = (i, COLUMNS[name][unit])
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise ReferenceError(f"{where}: missing column(s) {missing}; need {[f'{c} [{next(iter(u))}]' for c, u in COLUMNS.items()]}")
    return cols


def load_reference(path) -> ReferenceData:
    """Read a CSV or HDF5 (.h5/.hdf5) reference file; :class:`ReferenceError` on a bad one."""
    path = Path(path)
    if not path.is_file():
        raise ReferenceError(f"{path}: no such file")
    if path.suffix.lower() in (".h5", ".hdf5"):
        return _load_h5(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ReferenceError(f"{path}: not UTF-8 text (byte {e.start}); save it as UTF-8 CSV, or give an .h5 file") from None
    meta, rows = {}, []
    for line in text.splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if ":" in s:
                k, v = s[1:].split(":", 1)
                meta[k.strip()] = v.strip()
            continue
        rows.append(s)
    if not rows:
        raise ReferenceError(f"{path}: no header line (expected 'normal_force [N],nu [-],nu_sigma [-]')")
    table = list(csv.reader(_io.StringIO("\n".join(rows))))
    cols = _parse_header(path, table[0])
    values = {c: [] for c in COLUMNS}
    for r, row in enumerate(table[1:], start=1):
        for c, (i, scale) in cols.items():
            try:
                values[c].append(float(row[i]) * scale)
            except (IndexError, ValueError):
                raise ReferenceError(f"{path}: data row {r}: column {c!r} is missing or not a number: {row}") from None
    loads = np.array(values["normal_force"])
    nu, sigma = np.array(values["nu"]), np.array(values["nu_sigma"])
    _check(path, loads, nu, sigma)
    return ReferenceData(tuple(float(v) for v in loads), nu, sigma, meta, str(path))


def _load_h5(path) -> ReferenceData:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ReferenceError(f"{path}: not an HDF5 file that can be opened ({e}); give a CSV or an HDF5 file") from None
    with f:
        values = {}
        for c, units in COLUMNS.items():
            if c not in f:
                raise ReferenceError(f"{path}: missing dataset {c!r}; need {list(COLUMNS)}")
            unit = f[c].attrs.get("units")
            unit = unit.decode() if isinstance(unit, bytes) else unit
            if unit not in units:
                raise ReferenceError(f"{path}: dataset {c!r} has units {unit!r}; allowed: {sorted(units)}")
            values[c] = np.asarray(f[c][()], float).ravel() * units[unit]
        meta = {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in f.attrs.items()}
    loads = values["normal_force"]
    _check(path, loads, values["nu"], values["nu_sigma"])
    return ReferenceData(tuple(float(v) for v in loads), values["nu"], values["nu_sigma"], meta, str(path))


def save_reference(path, ref: ReferenceData) -> None:
    """Write ``ref`` as CSV (atomically), metadata as comment lines."""
    lines = [f"# {k}: {v}" for k, v in ref.meta.items()]
    lines.append("normal_force [N],nu [-],nu_sigma [-]")
    for load, nu, sig in zip(ref.loads, ref.nu, ref.sigma):
        lines.append(f"{load:g},{nu:.6f},{sig:.6f}")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")


def format_table(ref: ReferenceData, predicted=None, predicted_sigma=None) -> str:
    """A plain-text table of the reference (and a prediction beside it)."""
    head = "normal force [N]   nu ref          " + ("   nu model" if predicted is not None else "")
    out = [head]
    for i, load in enumerate(ref.loads):
        row = f"{load:16.0f}   {ref.nu[i]:.3f} +- {ref.sigma[i]:.3f}"
        if predicted is not None:
            ps = "" if predicted_sigma is None else f" +- {predicted_sigma[i]:.3f}"
            row += f"   {predicted[i]:.3f}{ps}"
        out.append(row)
    return "\n".join(out)
