"""Sensitivity studies: normalised sensitivities d ln y / d ln theta of any outcome at
operating points, with confidence bands from an ensemble (the seed's Figures 6 and 22
are such studies, one parameter at a time).

For each member (a particle set) and each parameter, a central difference of ln y in ln theta
with relative step h, on the same member (common random numbers); then the ensemble mean and
its Student-t interval (dem_jax.measure.stats). The outcome is any host function, so a forward-mode
derivative can stand in for the difference where it is trusted.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import numpy as np

from dem_jax.measure import stats


@dataclasses.dataclass(frozen=True)
class Sensitivity:
    """Normalised sensitivities at one operating point: per parameter, the ensemble summary
    (mean, sem, interval) of d ln y / d ln theta, and the per-member values (M, P)."""

    point: dict
    names: tuple
    summaries: tuple
    members: np.ndarray

    def table(self) -> str:
        rows = [f"{n:>10s}  {s.mean:+.3f}  [{s.lo:+.3f}, {s.hi:+.3f}]" for n, s in zip(self.names, self.summaries)]
        return "\n".join([f"at {self.point}: d ln y / d ln theta, mean [{self.summaries[0].level:.0%} interval]"] + rows)


def normalised_sensitivity(outcome: Callable, point: dict, members: Sequence, h: float = 0.05,
                           names: Sequence[str] = None, level: float = 0.95) -> Sensitivity:
    """d ln y / d ln theta for each parameter in ``names`` (default: all of ``point``).

    outcome(params: dict, member) -> y > 0 (a float). point: {name: value > 0}. members: the
    ensemble (keys, particle sets...), at least 2. h: relative step (theta (1 +- h)).
    """
    return normalised_sensitivities(lambda p, m: {"y": outcome(p, m)}, point, members, h, names, level)["y"]


def normalised_sensitivities(outcome: Callable, point: dict, members: Sequence, h: float = 0.05,
                             names: Sequence[str] = None, level: float = 0.95) -> dict:
    """As :func:`normalised_sensitivity` for an outcome with several values from one run:
    outcome(params, member) -> {outcome name: y > 0}. Returns {outcome name: Sensitivity}."""
    names = tuple(point if names is None else names)
    members = list(members)
    if len(members) < 2:
        raise ValueError("normalised_sensitivity: the confidence band needs at least 2 members")
    if not 0 < h < 0.5:
        raise ValueError(f"normalised_sensitivity: h must lie in (0, 0.5); got {h}")
    bad = [n for n in names if not point.get(n, 0) > 0]
    if bad:
        raise ValueError(f"normalised_sensitivity: parameters {bad} must be in point and > 0 (a log derivative)")
    values = {}  # outcome name -> (M, P)
    for j, name in enumerate(names):
        for i, m in enumerate(members):
            up = outcome({**point, name: point[name] * (1 + h)}, m)
            down = outcome({**point, name: point[name] * (1 - h)}, m)
            for key in up:
                if not (up[key] > 0 and down[key] > 0):
                    raise ValueError(f"normalised_sensitivity: the outcome must be > 0; got {key} = {up[key]}, "
                                     f"{down[key]} for {name} on member {i}")
                values.setdefault(key, np.zeros((len(members), len(names))))[i, j] = \
                    (np.log(up[key]) - np.log(down[key])) / (np.log1p(h) - np.log1p(-h))
    return {key: Sensitivity(dict(point), names, tuple(stats.summarize(v[:, j], level) for j in range(len(names))), v)
            for key, v in values.items()}


def plot_sensitivities(results: Sequence[Sensitivity], x_name: str, title: str = ""):
    """The normalised sensitivities against one operating-point coordinate, with their bands
    (drawn by dem_jax.plot.plot_bands)."""
    from dem_jax.plot import plot_bands

    x = [r.point[x_name] for r in results]
    bands = {name: ([r.summaries[j].mean for r in results], [r.summaries[j].lo for r in results],
                    [r.summaries[j].hi for r in results]) for j, name in enumerate(results[0].names)}
    return plot_bands(x, bands, xlabel=x_name, ylabel="d ln y / d ln theta", title=title)
