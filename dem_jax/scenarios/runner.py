"""Resumable runs of a scenario into a folder: the driver behind ``dem-jax run``.

A :class:`Scenario` says how to prepare a start (the fill and settling that are not the
measurement), what to run from it (a :class:`Plan`), what its outcomes are and which figures
show them. :func:`run_scenario` runs each member in segments and, after every segment, saves
what a restart needs, so that a run killed at any moment continues with ``resume=True`` to
the same result, bit for bit, as a run never stopped. The folder::

  settings.toml            the scenario's settings (a run resumes only with the same ones)
  run.json                 members, seed, frames: the rest of what decides the result
  member_K/prepared.h5     checkpoint of the prepared start
  member_K/records/        the observables, one .npz per completed segment
  member_K/checkpoint.h5   the state after the last completed segment (with config and params)
  member_K/trajectory.h5   H5MD: a frame at the start and after each segment
  member_K/outcomes.json   the member's outcomes, once it has finished
  outcomes.json            every member's outcomes, and the mean and standard error of each
                           number over the members
  *.png                    the scenario's figures

A segment's records are written before its checkpoint and its frame after it, so a kill between
them loses nothing: on resume the records and frames past the checkpoint are dropped, and a
missing last frame is written again from the checkpoint's state.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Callable, Optional, Protocol

import numpy as np

from ..io.checkpoint import load_checkpoint, save_checkpoint
from ..io.files import atomic_path, check_writable, write_json, write_text
from ..io.trajectory import TrajectoryWriter
from ..simulate import run
from ..state import SimConfig, SimState
from .files import settings_text as schema_text


@dataclasses.dataclass(frozen=True)
class Plan:
    """The measured run from a prepared state: ``n_steps`` steps, ``observe(state, params)``
    (a dict of arrays) recorded every ``record_every`` steps (a multiple of the config's rebuild unit or a divisor
    of it), ``max_overlap``: the door check's largest initial overlap (fraction of the radius)."""

    n_steps: int
    observe: Callable
    record_every: int
    max_overlap: float = 0.05


class Scenario(Protocol):
    """What ``dem-jax run`` needs of a scenario.

    name: the command-line name; summary: one line of what it is. settings: its frozen
    dataclass; schema: the TOML keys (:mod:`dem_jax.scenarios.files`). quick(): the settings
    of a small, fast version.
    prepare(settings, key, progress) -> (state, params, config): the start, particles settled
    and bodies set, state.step a multiple of the config's rebuild unit.
    plan(settings, state, config) -> Plan. extend(settings, records, steps_done) -> int: steps
    to run on after the plan (0 when done; records: the arrays so far).
    outcomes(settings, start, final, records, config) -> dict of numbers and lists (JSON).
    figures(settings, members, folder) -> [paths]: members is a list of {"records",
    "outcomes", "start", "final"} of the finished members.
    """

    name: str
    settings: type
    schema: tuple
    summary: str

    def quick(self): ...

    def prepare(self, settings, key, progress: bool): ...

    def plan(self, settings, state: SimState, config: SimConfig) -> Plan: ...

    def extend(self, settings, records: dict, steps_done: int) -> int: ...

    def outcomes(self, settings, start: SimState, final: SimState, records: dict, config: SimConfig) -> dict: ...

    def figures(self, settings, members: list, folder: Path) -> list: ...


class RunFolderError(ValueError):
    """A run folder that cannot be started or resumed as asked; the message says why and what to do."""


@dataclasses.dataclass
class RunResult:
    """What :func:`run_scenario` returns: the folder, the summary written to outcomes.json
    ({"members": [...], "mean": {...}, "stderr": {...}}), the figures written, and
    ``finished`` (False when ``max_segments`` stopped it: resume to go on)."""

    folder: Path
    summary: dict
    figures: list
    finished: bool


def run_scenario(scenario: Scenario, settings, out, members: int = 1, seed: int = 0, frames: int = 50,
                 resume: bool = False, progress: bool = False, max_segments: Optional[int] = None,
                 settings_text: Optional[str] = None) -> RunResult:
    """Run ``members`` realisations (particle sets from keys seed, seed + 1, ...) of
    ``scenario`` with ``settings`` into the folder ``out`` (layout: module doc).

    frames: segments per member (each ends with a checkpoint and a trajectory frame; the last
    may be shorter). resume: continue the run in ``out`` (it must
    have been started with the same settings, members, seed and frames); without it ``out``
    must not hold a run. max_segments: stop after this many segments in this call (a
    resumable pause; None: run to the end). settings_text: the TOML of ``settings``, written
    to the folder (default: from the scenario's schema).
    Raises RunFolderError (folder), ValueError (settings, from the scenario), and
    SimulationError (a failed run: the last checkpoint stays for inspection).
    """
    if members < 1 or frames < 1:
        raise ValueError(f"members={members} and frames={frames} must be >= 1")
    folder = Path(out)
    text = settings_text if settings_text is not None else schema_text(settings, scenario.schema,
                                                                        f"dem-jax {scenario.name}")
    meta = {"scenario": scenario.name, "members": members, "seed": seed, "frames": frames}
    _claim_folder(folder, text, meta, resume)
    budget = [math.inf if max_segments is None else max_segments]
    done = []
    for m in range(members):
        result = _run_member(scenario, settings, folder / f"member_{m}", seed + m, frames, progress, budget)
        if result is None:
            return RunResult(folder, {}, [], finished=False)
        done.append(result)
    summary = {"scenario": scenario.name, "members": [r["outcomes"] for r in done]}
    summary.update(_statistics([r["outcomes"] for r in done]))
    write_json(folder / "outcomes.json", summary)
    figures = [str(p) for p in scenario.figures(settings, done, folder)]
    return RunResult(folder, summary, figures, finished=True)


def _claim_folder(folder: Path, text: str, meta: dict, resume: bool) -> None:
    """Check ``folder`` before any simulation: a new run needs a folder without one; a resumed
    run needs the same settings and plan."""
    settings_file, meta_file = folder / "settings.toml", folder / "run.json"
    if resume:
        if not settings_file.exists():
            raise RunFolderError(f"{folder}: no run to resume here (no settings.toml); run without --resume to start one")
        if settings_file.read_text(encoding="utf-8") != text:
            raise RunFolderError(f"{folder}: the run here was started with other settings ({settings_file}); resume "
                                 "it with that file (--config), or start a new run in another folder")
        try:
            old = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise RunFolderError(f"{meta_file}: unreadable ({e}); the run cannot be resumed, start a new one") from None
        if old != meta:
            diff = {k: (old.get(k), v) for k, v in meta.items() if old.get(k) != v}
            raise RunFolderError(f"{folder}: the run here was started with {', '.join(f'{k}={a}' for k, (a, _) in diff.items())}, "
                                 f"not {', '.join(f'{k}={b}' for k, (_, b) in diff.items())}; resume it with those")
        return
    if settings_file.exists():
        raise RunFolderError(f"{folder}: holds a run already; continue it with --resume, or choose another --out")
    check_writable(settings_file)
    write_text(settings_file, text)
    write_json(meta_file, meta)


def _run_member(scenario: Scenario, settings, folder: Path, key_seed: int, frames: int, progress: bool,
                budget: list) -> Optional[dict]:
    """One member to its end (a dict of its records, outcomes, start and final states), or
    None when the segment budget ran out first."""
    import jax

    finished = folder / "outcomes.json"
    prepared, checkpoint, traj = folder / "prepared.h5", folder / "checkpoint.h5", folder / "trajectory.h5"
    if prepared.exists():
        start, config, params = load_checkpoint(prepared)
    else:
        start, params, config = scenario.prepare(settings, jax.random.PRNGKey(key_seed), progress)
        save_checkpoint(prepared, start, config, params)
    plan = scenario.plan(settings, start, config)
    unit = math.lcm(config.step_unit, plan.record_every)
    if plan.n_steps % unit:
        raise ValueError(f"{scenario.name}: the plan's {plan.n_steps} steps are not whole units of {unit} steps")
    segment = unit * math.ceil(plan.n_steps / unit / frames)
    step0 = int(start.step)
    state = start
    if checkpoint.exists():
        state, config, params = load_checkpoint(checkpoint)
    records = _load_records(folder / "records", int(state.step))  # and those of a segment cut short removed
    if finished.exists():
        outcomes = json.loads(finished.read_text(encoding="utf-8"))
        return {"records": _timed(records, plan, config), "outcomes": outcomes, "start": start, "final": state}
    if checkpoint.exists():
        writer = TrajectoryWriter.reopen(traj, int(state.step))
        if writer.last_step < int(state.step):
            writer.append(state)
    else:
        writer = TrajectoryWriter(traj, start.particles, config, start.walls, start.bodies)
        writer.append(state)
    bar = _bar(progress, scenario.name, folder.name, plan.n_steps, int(state.step) - step0)
    try:
        while True:
            done = int(state.step) - step0
            target = _target(scenario, settings, plan, unit, records, done)
            if done >= target:
                break
            if budget[0] <= 0:
                return None
            n = min(segment, target - done)
            res = run(state, params, config, n, observe=plan.observe, record_every=plan.record_every, grow=True,
                      max_overlap=plan.max_overlap)
            state, config = res.state, res.config
            rec = jax.tree_util.tree_map(np.asarray, res.records)
            _save_records(folder / "records", int(state.step) - n, int(state.step), rec)
            records.append(rec)
            save_checkpoint(checkpoint, state, config, params)
            writer.append(state)
            budget[0] -= 1
            if bar is not None:
                bar.total = target
                bar.update(n)
    finally:
        writer.close()
        if bar is not None:
            bar.close()
    all_records = _timed(records, plan, config)
    outcomes = scenario.outcomes(settings, start, state, all_records, config)
    write_json(finished, outcomes)
    return {"records": all_records, "outcomes": outcomes, "start": start, "final": state}


_SEGMENT = re.compile(r"^(\d+)-(\d+)\.npz$")


def _save_records(folder: Path, first: int, last: int, records: dict) -> None:
    with atomic_path(folder / f"{first:012d}-{last:012d}.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **records)


def _load_records(folder: Path, upto: int) -> list:
    """The saved segments' records up to step ``upto`` in order (later ones, left by a kill
    before their checkpoint, are removed)."""
    out = []
    for path, _, last in _segment_files(folder):
        if last > upto:
            path.unlink()
            continue
        with np.load(path) as data:
            out.append({k: data[k] for k in data.files})
    return out


def _segment_files(folder: Path) -> list:
    """[(path, first step, last step)] of the segments' record files in ``folder``, in order."""
    found = []
    for path in sorted(folder.glob("*.npz")) if folder.exists() else []:
        m = _SEGMENT.match(path.name)
        if m is not None:
            found.append((path, int(m.group(1)), int(m.group(2))))
    return found


def read_member(folder) -> dict:
    """The records a member folder holds so far, read only (its run may be going on, or have
    been interrupted): {name: (R, ...) arrays joined over the saved segments, "time": (R,) [s]
    of each record since the start}. Raises RunFolderError when the folder has no prepared start."""
    folder = Path(folder)
    if not (folder / "prepared.h5").exists():
        raise RunFolderError(f"{folder}: no prepared.h5 here; give a member folder of a run (member_K)")
    _, config, _ = load_checkpoint(folder / "prepared.h5")
    segments, steps = [], []
    for path, first, last in _segment_files(folder / "records"):
        with np.load(path) as data:
            segments.append({k: data[k] for k in data.files})
        n = len(next(iter(segments[-1].values())))
        steps.append(first + (np.arange(n) + 1) * (last - first) // max(n, 1))
    out = _concat(segments)
    out["time"] = np.concatenate(steps) * config.dt if steps else np.zeros(0)
    return out


def _target(scenario: Scenario, settings, plan: Plan, unit: int, records: list, done: int) -> int:
    """The step count the member runs to: the plan's, and each extension the scenario asked for
    when the run reached the count before (replayed from the records, so that a resumed run
    decides as the uninterrupted one did)."""
    target = plan.n_steps
    if done < target:
        return target
    joined = _concat(records)
    while done >= target:
        upto = target // plan.record_every
        extra = scenario.extend(settings, {k: v[:upto] for k, v in joined.items()}, target)
        if extra <= 0:
            return target
        target += unit * math.ceil(extra / unit)
    return target


def _bar(progress: bool, name: str, member: str, total: int, done: int):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=done, unit="step", desc=f"{name} {member}", leave=False)


def _timed(records: list, plan: Plan, config: SimConfig) -> dict:
    """The segments' records joined, with "time" [s] of each record since the start."""
    out = _concat(records)
    n = len(next(iter(out.values()))) if out else 0
    out["time"] = (np.arange(n) + 1) * plan.record_every * config.dt
    return out


def _concat(records: list) -> dict:
    if not records:
        return {}
    return {k: np.concatenate([r[k] for r in records], axis=0) for k in records[0]}


def _statistics(outcomes: list) -> dict:
    """{"mean": {...}, "stderr": {...}} over members of every number (and list of numbers of
    one length) the members share; stderr is omitted for one member."""
    mean, err = {}, {}
    for key in outcomes[0]:
        values = [o.get(key) for o in outcomes]
        try:
            a = np.asarray(values, np.float64)
        except (TypeError, ValueError):
            continue
        if a.dtype != np.float64 or a.ndim > 2:
            continue
        mean[key] = a.mean(axis=0).tolist()
        if len(outcomes) > 1:
            err[key] = (a.std(axis=0, ddof=1) / math.sqrt(len(outcomes))).tolist()
    return {"mean": mean, "stderr": err} if len(outcomes) > 1 else {"mean": mean}
