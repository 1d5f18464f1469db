"""The generic side of calibration: what every experiment's model gives the fits.

An experiment's model (the shear tester, :mod:`calibration.shear`; the vibrated bed,
:mod:`calibration.vibrated_bed`) maps a point u of the unconstrained parameter space
(:mod:`calibration.transforms`) to its outcomes over an ensemble of M particle sets. The
fits (:mod:`calibration.fit`, :mod:`calibration.joint`) know only this protocol.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Protocol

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
    """One model evaluation at u: nu (M, L) per member; jac (M, L, P) d nu / d u or None."""

    u: np.ndarray
    nu: np.ndarray
    jac: Optional[np.ndarray] = None

    @property
    def mean(self) -> np.ndarray:
        return members_mean(self.nu)[0]

    @property
    def sem(self) -> np.ndarray:
        return members_mean(self.nu)[1]

    @property
    def jac_mean(self) -> np.ndarray:
        return self.jac.mean(0)




class EnsembleModel(Protocol):
    """The calibration model protocol.

    space: the fitted parameters. n_members: M. n_calls: simulator runs so far (one per
    member per evaluation). predict(u): the outcomes (M, L) at u. evaluate(u): the outcomes
    and their Jacobian d y / d u (M, L, P), for the models that have one.
    """

    space: ParameterSpace
    n_members: int
    n_calls: int

    def predict(self, u) -> Evaluation: ...

    def evaluate(self, u) -> Evaluation: ...
