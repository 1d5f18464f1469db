"""Reference data: the measured outcomes of an experiment under a series of conditions.

A reference is a table, one row per condition (a shear tester's normal load, a vibrated
bed's shaking strength), with one or more measured outcomes and their standard
uncertainties. Its :class:`TableFormat` (one per experiment, beside its model) names the
columns, their units and the checks a row must pass. The shear tester's CSV (the shipped
files are in ``calibration/data/``)::

    # quantity: effective wall friction nu = shear force / normal force
    # source: where the numbers come from
    # any_key: any value            (comment lines "# key: value" become metadata)
    normal_force [N],nu [-],nu_sigma [-]
    400,0.51,0.03
    300,0.54,0.03

Columns (any order; units in square brackets are required; extra columns are ignored): the
condition; each outcome ``name``; its uncertainty ``name_sigma`` (> 0, used to weight the
loss) in the same units.

HDF5 format: one 1-D dataset per column (same length), each with a ``units`` attribute;
root attributes become metadata.

The outcomes are flattened row by row: ``values[r * O + o]`` is outcome o of row r, the
order in which the experiment's model returns them.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import math
from pathlib import Path

import numpy as np

from dem_jax.io import atomic_path

DATA_DIR = Path(__file__).parent / "data"
SEED_REFERENCE = DATA_DIR / "shear_seed.csv"
SYNTHETIC_REFERENCE = DATA_DIR / "shear_synthetic.csv"  # mu = 0.7, 96 particle sets
SYNTHETIC_REFERENCE_MU09 = DATA_DIR / "shear_synthetic_mu09.csv"  # mu = 0.9, 144 sets: nu is steeper there
SYNTHETIC_REFERENCE_3D = DATA_DIR / "shear_synthetic_3d.csv"  # the 3-D cell at mu = 0.4, 24 sets
VIBRATED_BED_REFERENCE = DATA_DIR / "vibrated_bed_synthetic.csv"  # eps = 0.7, mu = 0.5


class ReferenceError(ValueError):
    """A reference file that cannot be used; the message names the file and the fix."""


@dataclasses.dataclass(frozen=True)
class Column:
    """A column: its name, its units (name -> factor to the first, the unit used inside),
    what it is, the range (low, high) its values must lie in, in the first unit, and why
    (for the message)."""

    name: str
    units: dict
    doc: str = ""
    low: float = -math.inf
    high: float = math.inf
    why: str = ""

    @property
    def unit(self) -> str:
        return next(iter(self.units))

    @property
    def header(self) -> str:
        return f"{self.name} [{self.unit}]"

    @property
    def suffix(self) -> str:
        """' N' after a value in text; '' for a dimensionless column."""
        return "" if self.unit in ("-", "1") else f" {self.unit}"


@dataclasses.dataclass(frozen=True)
class TableFormat:
    """The reference table of one experiment: the ``condition`` column (one row per
    condition, ``decreasing``: strictly decreasing in the order applied), the ``outcomes``
    (each with a ``<name>_sigma`` column in the same units) and at most ``max_rows`` rows.
    ``row_name`` says what a row is (in messages), ``order_reason`` why the order is required."""

    experiment: str
    condition: Column
    outcomes: tuple
    row_name: str
    max_rows: int = 20
    decreasing: bool = False
    order_reason: str = ""

    @property
    def columns(self) -> tuple:
        sig = tuple(dataclasses.replace(c, name=c.name + "_sigma", low=0.0, high=math.inf) for c in self.outcomes)
        return (self.condition,) + tuple(self.outcomes) + sig

    def header(self) -> str:
        return ",".join(c.header for c in self.columns)

    def labels(self, conditions) -> tuple:
        """One label per flattened outcome, e.g. 'nu at 400 N'."""
        cond = self.condition
        return tuple(f"{o.name} at {cond.name} = {c:g}{cond.suffix}" for c in conditions for o in self.outcomes)


SHEAR_FORMAT = TableFormat(
    experiment="shear test",
    condition=Column("normal_force", {"N": 1.0, "kN": 1000.0}, "the normal force of each load state", low=0.0),
    outcomes=(Column("nu", {"-": 1.0, "1": 1.0}, "the effective wall friction, shear force / normal force",
                     low=0.0, high=5.0),),
    row_name="load state", decreasing=True, order_reason="the tester steps the load down",
)


@dataclasses.dataclass(frozen=True)
class ReferenceData:
    """conditions (R,) in the format's condition unit, in the order applied; values (L,)
    and sigma (L,) the outcomes flattened row by row (L = R x outcomes per row), in their
    units; meta: str -> str; format: the experiment's :class:`TableFormat`."""

    conditions: tuple
    values: np.ndarray
    sigma: np.ndarray
    meta: dict
    path: str = ""
    format: TableFormat = SHEAR_FORMAT

    def __post_init__(self):
        object.__setattr__(self, "conditions", tuple(float(v) for v in self.conditions))
        object.__setattr__(self, "values", np.asarray(self.values, float).ravel())
        object.__setattr__(self, "sigma", np.asarray(self.sigma, float).ravel())
        _check(self.path or "<ReferenceData>", self.format, np.asarray(self.conditions),
               self.values.reshape(len(self.conditions), -1) if self.conditions else self.values[:, None],
               self.sigma.reshape(len(self.conditions), -1) if self.conditions else self.sigma[:, None])

    @property
    def labels(self) -> tuple:
        return self.format.labels(self.conditions)

    def text(self) -> str:
        """One line per outcome: its label, value and sigma."""
        width = max(len(s) for s in self.labels)
        return "\n".join(f"  {k:{width}s}  {v:.4g} +- {s:.3g}" for k, v, s in zip(self.labels, self.values, self.sigma))

    def rows(self, flat) -> np.ndarray:
        """A flattened outcome vector (L,) as (R, outcomes per row)."""
        return np.asarray(flat, float).reshape(len(self.conditions), len(self.format.outcomes))


def _check(where, fmt: TableFormat, cond, values, sigma):
    n, rows = len(cond), fmt.row_name
    if n == 0:
        raise ReferenceError(f"{where}: no data rows")
    if n > fmt.max_rows:
        raise ReferenceError(f"{where}: {n} data rows; a {fmt.experiment} has at most {fmt.max_rows} {rows}s "
                             "(each row is one, and each costs a stage of the simulation)")
    o = len(fmt.outcomes)
    if values.shape != (n, o) or sigma.shape != (n, o):
        raise ReferenceError(f"{where}: {fmt.condition.name} and every outcome and its sigma must have the same "
                             f"length ({n} {rows}s x {o} outcomes)")
    columns = [(fmt.condition, cond)] + [(c, values[:, k]) for k, c in enumerate(fmt.outcomes)] + \
              [(fmt.columns[1 + o + k], sigma[:, k]) for k in range(o)]
    for col, x in columns:
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ReferenceError(f"{where}: {col.name} is NaN or infinite in data row(s) {(bad + 1).tolist()}")
    for col, x in columns:
        if col.name.endswith("_sigma") and np.any(x <= 0):
            raise ReferenceError(f"{where}: {col.name} must be > 0 (a standard uncertainty); got {x.tolist()}")
        why = f" ({col.why})" if col.why else ""
        if col.high == math.inf and col.low > -math.inf and np.any(x <= col.low):
            raise ReferenceError(f"{where}: {col.name} must be > {col.low:g}{why}; got {x.tolist()}")
        if col.high < math.inf and (np.any(x < col.low) or np.any(x > col.high)):
            raise ReferenceError(f"{where}: {col.name} must lie in [{col.low:g}, {col.high:g}]{why}; got {x.tolist()}")
    if fmt.decreasing and n > 1 and np.any(np.diff(cond) >= 0):
        raise ReferenceError(f"{where}: {fmt.condition.name} must be strictly decreasing in the order applied "
                             f"({fmt.order_reason}); got {cond.tolist()}")


def _parse_header(where, fmt: TableFormat, header):
    """'name [unit]' -> {name: (index, scale)}."""
    known = {c.name: c for c in fmt.columns}
    cols = {}
    for i, h in enumerate(header):
        h = h.strip()
        if "[" not in h or not h.endswith("]"):
            raise ReferenceError(f"{where}: column {h!r} has no unit; write it as 'name [unit]', "
                                 f"e.g. {fmt.condition.header!r}")
        name, unit = h[: h.index("[")].strip(), h[h.index("[") + 1 : -1].strip()
        if name not in known:
            continue  # extra columns are allowed and ignored
        if unit not in known[name].units:
            raise ReferenceError(f"{where}: column {name!r} has unit [{unit}]; allowed: {sorted(known[name].units)}")
        cols[name] = (i, known[name].units[unit])
    missing = [c for c in known if c not in cols]
    if missing:
        raise ReferenceError(f"{where}: missing column(s) {missing}; need {[c.header for c in fmt.columns]}")
    return cols


def _table(where, fmt: TableFormat, columns: dict, meta: dict) -> ReferenceData:
    """ReferenceData from {column name: values in the first unit}, checked."""
    o = fmt.outcomes
    cond = np.asarray(columns[fmt.condition.name], float)
    values = np.stack([np.asarray(columns[c.name], float) for c in o], axis=1)
    sigma = np.stack([np.asarray(columns[c.name + "_sigma"], float) for c in o], axis=1)
    _check(where, fmt, cond, values, sigma)
    return ReferenceData(tuple(cond), values.ravel(), sigma.ravel(), meta, str(where), fmt)


def load_reference(path, fmt: TableFormat = SHEAR_FORMAT) -> ReferenceData:
    """Read a CSV or HDF5 (.h5/.hdf5) reference file of ``fmt``; :class:`ReferenceError` on a bad one."""
    path = Path(path)
    if not path.is_file():
        raise ReferenceError(f"{path}: no such file")
    if path.suffix.lower() in (".h5", ".hdf5"):
        return _load_h5(path, fmt)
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
        raise ReferenceError(f"{path}: no header line (expected {fmt.header()!r})")
    table = list(csv.reader(_io.StringIO("\n".join(rows))))
    cols = _parse_header(path, fmt, table[0])
    values = {c: [] for c in cols}
    for r, row in enumerate(table[1:], start=1):
        for c, (i, scale) in cols.items():
            try:
                values[c].append(float(row[i]) * scale)
            except (IndexError, ValueError):
                raise ReferenceError(f"{path}: data row {r}: column {c!r} is missing or not a number: {row}") from None
    return _table(path, fmt, values, meta)


def _load_h5(path, fmt: TableFormat) -> ReferenceData:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ReferenceError(f"{path}: not an HDF5 file that can be opened ({e}); give a CSV or an HDF5 file") from None
    with f:
        values = {}
        for col in fmt.columns:
            c = col.name
            if c not in f:
                raise ReferenceError(f"{path}: missing dataset {c!r}; need {[k.name for k in fmt.columns]}")
            unit = f[c].attrs.get("units")
            unit = unit.decode() if isinstance(unit, bytes) else unit
            if unit not in col.units:
                raise ReferenceError(f"{path}: dataset {c!r} has units {unit!r}; allowed: {sorted(col.units)}")
            values[c] = np.asarray(f[c][()], float).ravel() * col.units[unit]
        meta = {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in f.attrs.items()}
    return _table(path, fmt, values, meta)


def save_reference(path, ref: ReferenceData) -> None:
    """Write ``ref`` as CSV (atomically), metadata as comment lines."""
    fmt = ref.format
    lines = [f"# {k}: {v}" for k, v in ref.meta.items()]
    lines.append(fmt.header())
    values, sigma = ref.rows(ref.values), ref.rows(ref.sigma)
    for r, c in enumerate(ref.conditions):
        lines.append(",".join([f"{c:g}"] + [f"{v:.6g}" for v in values[r]] + [f"{s:.6g}" for s in sigma[r]]))
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
