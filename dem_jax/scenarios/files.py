"""Scenario settings in TOML files, with units.

A scenario (a frozen dataclass such as :class:`~dem_jax.scenarios.shear_tester.ShearTester`)
declares a schema: which ``[section] key`` of the file sets which field, and the kind of
quantity it is. Dimensional values are strings with a unit (``width = "40 mm"``), so a file
never leaves the unit to be guessed; dimensionless values and counts are plain numbers. Keys
left out keep the scenario's defaults. Unknown sections or keys, a value without a unit (or
with a unit of the wrong kind), and values the scenario refuses are errors that name the file
and the key, before any simulation.

    tester = read_settings("my_tester.toml", ShearTester, SHEAR_TESTER_FILE)
    print(settings_text(ShearTester(), SHEAR_TESTER_FILE))   # the file of the defaults

A key's field may be a dotted path (``"mill.diameter"``: the field ``diameter`` of the
dataclass in the field ``mill``), and a key with ``many`` takes a list of values
(``loads = ["400 N", "300 N"]``, a tuple in the dataclass).
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from pathlib import Path
from typing import NamedTuple

UNITS = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6},
    "force": {"N": 1.0, "kN": 1e3},
    "speed": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "density": {"kg/m^3": 1.0, "g/cm^3": 1e3},
    "stiffness": {"N/m": 1.0, "kN/m": 1e3, "MN/m": 1e6},
    "time": {"s": 1.0, "ms": 1e-3},
    "mass": {"kg": 1.0, "g": 1e-3},
    "frequency": {"Hz": 1.0},
}
PLAIN = ("number", "count", "text")  # kinds written without a unit
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S+)\s*$")


class SettingsError(ValueError):
    """A settings file that cannot be used; the message names the file and the key."""


class Key(NamedTuple):
    """One ``[section] name`` of a file: the dataclass field it sets, the kind of quantity
    (a key of :data:`UNITS`, or "number", "count"), the unit it is written in by
    :func:`settings_text`, and a short description. ``optional``: the field may be None
    (the key left out). ``many``: a list of such values (a tuple field)."""

    section: str
    name: str
    field: str
    kind: str
    unit: str = ""
    doc: str = ""
    optional: bool = False
    many: bool = False


def _value(where: str, key: Key, raw):
    if key.kind == "size-fractions":
        pairs = raw if isinstance(raw, list) else None
        if not pairs or not all(isinstance(p, list) and len(p) == 2 for p in pairs):
            raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r}: must be a list of [size, fraction] "
                                f"pairs, e.g. [[\"4 cm\", 0.5], [\"3 cm\", 0.5]]")
        size, frac = key._replace(kind="length"), key._replace(kind="number")
        return tuple((_value(where, size, d), _value(where, frac, f)) for d, f in pairs)
    if key.many:
        if not isinstance(raw, list) or not raw:
            raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r}: must be a list of values, e.g. "
                                f"[{_format(key._replace(many=False), 1.0 if key.kind not in PLAIN else 1)}]")
        return tuple(_value(where, key._replace(many=False), v) for v in raw)
    if key.kind == "text":
        if not isinstance(raw, str):
            raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r}: must be a string in quotes")
        return raw
    if key.kind in PLAIN:
        ok = isinstance(raw, int) if key.kind == "count" else isinstance(raw, (int, float))
        if not ok or isinstance(raw, bool):
            what = "a whole number" if key.kind == "count" else "a plain number (no unit)"
            raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r}: must be {what}")
        return raw if key.kind == "count" else float(raw)
    units = UNITS[key.kind]
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        si = next(u for u, scale in units.items() if scale == 1.0)
        raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r} has no unit; write it as a string with one "
                            f"of {list(units)}: \"{raw} {si}\" if it is in {si}, or \"{raw / units[key.unit]:g} "
                            f"{key.unit}\"")
    m = _QUANTITY.match(raw) if isinstance(raw, str) else None
    if m is None:
        raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r}: write a number and a unit, e.g. "
                            f"\"1.5 {key.unit}\"")
    number, unit = float(m.group(1)), m.group(2)
    if unit not in units:
        raise SettingsError(f"{where}: {key.section}.{key.name} = {raw!r}: the unit of a {key.kind} is one of "
                            f"{list(units)}")
    return float(f"{number * units[unit]:.15g}")  # "1.8 mm" is 0.0018, not 0.0018000000000000002


def read_settings(path, cls, schema: tuple[Key, ...], base=None):
    """The dataclass ``cls`` (or ``base``, an instance, replaced field by field) with the
    values of the TOML file ``path``; :class:`SettingsError` naming the file and the key."""
    path = Path(path)
    where = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SettingsError(f"{where}: no such file") from None
    except UnicodeDecodeError as e:
        raise SettingsError(f"{where}: not UTF-8 text (byte {e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise SettingsError(f"{where}: not valid TOML: {e}") from None
    known = {(k.section, k.name): k for k in schema}
    sections = {k.section for k in schema}
    changes = {}
    for section, table in data.items():
        if section not in sections or not isinstance(table, dict):
            raise SettingsError(f"{where}: unknown section [{section}]; the sections are {sorted(sections)}")
        for name, raw in table.items():
            key = known.get((section, name))
            if key is None:
                names = sorted(k.name for k in schema if k.section == section)
                raise SettingsError(f"{where}: unknown key {section}.{name}; [{section}] has {names}")
            changes[key.field] = _value(where, key, raw)
    try:
        return _replaced(base if base is not None else cls(), changes)
    except (TypeError, ValueError) as e:
        fields = {k.field: f"{k.section}.{k.name}" for k in schema}
        named = [f"{fields[f]} ({f.split('.')[-1]})" for f in changes if re.search(rf"\b{f.split('.')[-1]}\b", str(e))]
        raise SettingsError(f"{where}: {'; '.join(named) + ': ' if named else ''}{e}") from None


def _replaced(instance, changes: dict):
    """``instance`` with the (dotted) fields of ``changes`` replaced, nested dataclasses too."""
    top, nested = {}, {}
    for path, value in changes.items():
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head, inner in nested.items():
        top[head] = _replaced(getattr(instance, head), inner)
    return dataclasses.replace(instance, **top)


def _get(instance, path: str):
    for name in path.split("."):
        instance = getattr(instance, name)
    return instance


def _format(key: Key, value) -> str:
    if key.kind == "size-fractions":
        size = key._replace(kind="length")
        return "[" + ", ".join(f"[{_format(size, d)}, {f!r}]" for d, f in value) + "]"
    if key.many:
        return "[" + ", ".join(_format(key._replace(many=False), v) for v in value) + "]"
    if key.kind == "text":
        return json.dumps(value)
    if key.kind in PLAIN:
        return repr(value)
    return f'"{value / UNITS[key.kind][key.unit]:.6g} {key.unit}"'


def settings_text(instance, schema: tuple[Key, ...], title: str = "") -> str:
    """The TOML file that :func:`read_settings` reads back as ``instance``, with a comment
    per key (optional keys that are None are written commented out)."""
    lines = [f"# {title}" if title else "# dem-jax settings",
             "# Dimensional values are strings with a unit; keys left out keep their defaults.", ""]
    section = None
    order = {k.section: i for i, k in reversed(list(enumerate(schema)))}  # each section where it first appears
    for key in sorted(schema, key=lambda k: order[k.section]):
        if key.section != section:
            if section is not None:
                lines.append("")
            lines.append(f"[{key.section}]")
            section = key.section
        value = _get(instance, key.field)
        kind = "length" if key.kind == "size-fractions" else key.kind
        units = f" [{', '.join(UNITS[kind])}]" if kind not in PLAIN else ""
        comment = f"  # {key.doc}{units}" if key.doc or units else ""
        if value is None and key.optional:
            lines.append(f"# {key.name} = ...{comment}")
        else:
            lines.append(f"{key.name} = {_format(key, value)}{comment}")
    return "\n".join(lines) + "\n"
