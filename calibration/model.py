"""The generic side of calibration: what every experiment gives the job and the fits.

An experiment (:class:`Experiment`; the shear tester, :mod:`calibration.shear`; the vibrated
bed, :mod:`calibration.vibrated_bed`; the registry, :mod:`calibration.experiments`) has a
reference table, a protocol and a model that maps a point u of the unconstrained parameter
space (:mod:`calibration.transforms`) to its outcomes over an ensemble of M particle sets.
The fits (:mod:`calibration.fit`, :mod:`calibration.joint`) and the job
(:mod:`calibration.job`) know only these protocols.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Optional, Protocol

import numpy as np

from .transforms import ParameterSpace


def members_mean(x) -> tuple:
    """(mean, standard error of the mean) over the leading (member) axis, host numpy."""
    x = np.asarray(x, float)
    n = x.shape[0]
    sem = x.std(0, ddof=1) / math.sqrt(n) if n > 1 else np.full(x.shape[1:], np.nan)
    return x.mean(0), sem


@dataclasses.dataclass
class Evaluation:
    """One model evaluation at u: outcomes (M, L) per member (L: the reference's flattened
    outcomes); jac (M, L, P) d outcomes / d u, or None."""

    u: np.ndarray
    outcomes: np.ndarray
    jac: Optional[np.ndarray] = None

    @property
    def mean(self) -> np.ndarray:
        return members_mean(self.outcomes)[0]

    @property
    def sem(self) -> np.ndarray:
        return members_mean(self.outcomes)[1]

    @property
    def jac_mean(self) -> np.ndarray:
        return self.jac.mean(0)




class EnsembleModel(Protocol):
    """The calibration model protocol.

    space: the fitted parameters. n_members: M. n_calls: simulator runs so far (one per
    member per evaluation). fixed: physical values of the parameters held fixed; tied:
    {parameter: the fitted one it follows}; adaptations: config changes made after failed
    runs. predict(u): the outcomes (M, L) at u. evaluate(u): the outcomes and their Jacobian
    d y / d u (M, L, P), for the models that have one. all_values(values): every parameter
    the model has, at the fitted ``values`` (physical), for the sensitivity report.
    with_space(space): the same samples with other fitted parameters.
    """

    space: ParameterSpace
    n_members: int
    n_calls: int
    fixed: dict
    tied: dict
    adaptations: list

    def predict(self, u) -> Evaluation: ...

    def evaluate(self, u) -> Evaluation: ...

    def all_values(self, values) -> dict: ...

    def with_space(self, space: ParameterSpace) -> "EnsembleModel": ...


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A calibration experiment, as the job (:mod:`calibration.job`) and ``dem-jax calibrate
    NAME`` see it. The experiment's *setup* is its protocol, a frozen dataclass (the shear
    tester, the vibrated bed) read from and written to a settings file.

    name, dim: ``dem-jax calibrate NAME [--dim DIM]``. format: its reference table;
    default_reference: the file used when none is given. parameters: the names it can fit;
    required: those every fit must include (with ``required_reason``); tangent: whether
    ``model.evaluate`` gives a Jacobian (the fit then runs Adam on it; without one,
    Gauss-Newton on secants, :func:`calibration.fit.fit_secant`); quick_members: the samples of
    the ``--quick`` job. setup_name: the key of the setup in result.json.

    Functions: setup(quick) the default protocol (quick: the smoke version);
    conditions(setup) the conditions it runs (a reference's first column); with_reference(setup,
    ref) the protocol under the reference's conditions (ValueError when it cannot measure them); model(setup, keys, space, progress) the
    :class:`EnsembleModel`; starts(name, setup) two default starts of a parameter;
    describe(setup) a line for the log; read_config(path, base) and config_text(setup) its
    settings file; figures(out, model, u) the experiment's own figures (file names);
    units(setup) a line on the units of result.json.
    """

    name: str
    summary: str
    format: object  # calibration.reference.TableFormat
    default_reference: object  # Path
    parameters: tuple
    setup: Callable
    conditions: Callable
    with_reference: Callable
    model: Callable
    starts: Callable
    describe: Callable
    read_config: Callable
    config_text: Callable
    units: Callable
    figures: Callable = lambda out, model, u: []
    required: tuple = ()
    required_reason: str = ""
    tangent: bool = False
    quick_members: int = 2
    setup_name: str = "setup"
    dim: int = 2

    @property
    def label(self) -> str:
        return f"calibrate {self.name}" + (f" --dim {self.dim}" if self.dim != 2 else "")
