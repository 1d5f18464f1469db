"""The time step and record plan the scenarios share."""

from __future__ import annotations

import math

from ..contact import collision_time


def disc_step(kn: float, density: float, d: float, steps_per_collision: int) -> float:
    """[s] the collision time of two discs of diameter ``d`` [m] (the lightest pair; eps = 1,
    the longest) over ``steps_per_collision``."""
    m = density * math.pi / 4 * d**2
    return float(collision_time(kn, m / 2, 1.0)) / steps_per_collision


def record_plan(duration: float, interval: float, dt: float) -> tuple[int, int]:
    """(record_every, n_steps): steps between records about ``interval`` [s] apart, and a run of
    at least ``duration`` [s] in whole records."""
    every = max(1, int(round(interval / dt)))
    return every, int(math.ceil(duration / (dt * every))) * every


class RecordPlan:
    """``record_every`` and ``n_steps`` for a scenario with ``duration`` and ``record_interval``
    [s] and a ``dt`` (a mixin of the scenarios' frozen dataclasses)."""

    @property
    def record_every(self) -> int:
        return record_plan(self.duration, self.record_interval, self.dt)[0]

    @property
    def n_steps(self) -> int:
        return record_plan(self.duration, self.record_interval, self.dt)[1]
