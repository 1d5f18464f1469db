"""Parameter transforms: optimisers work in an unconstrained space u, the simulator in
physical values p.

  friction  mu  = softplus(u)       (mu > 0)
  restitution eps = sigmoid(u)      (0 < eps < 1)
  stiffness kn  = exp(u)            (kn > 0)

A :class:`ParameterSpace` is an ordered tuple of named parameters, each with its transform
and an allowed physical range (checked at the door, with the name in the error).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class Transform:
    """A bijection between u (all reals) and a physical range."""

    name: str

    def forward(self, u):
        """u -> physical value."""
        if self.name == "softplus":
            return jax.nn.softplus(u)
        if self.name == "sigmoid":
            return jax.nn.sigmoid(u)
        if self.name == "log":
            return jnp.exp(u)
        raise ValueError(f"unknown transform {self.name!r}")

    def inverse(self, p: float) -> float:
        """physical value -> u (host, float)."""
        p = float(p)
        if self.name == "softplus":
            return p + math.log(-math.expm1(-p))  # log(exp(p) - 1), stable
        if self.name == "sigmoid":
            return math.log(p / (1.0 - p))
        if self.name == "log":
            return math.log(p)
        raise ValueError(f"unknown transform {self.name!r}")


SOFTPLUS, SIGMOID, LOG = Transform("softplus"), Transform("sigmoid"), Transform("log")


@dataclasses.dataclass(frozen=True)
class Parameter:
    """name; transform; lo, hi: allowed physical range (open at a transform's own bound)."""

    name: str
    transform: Transform
    lo: float
    hi: float

    def check(self, value: float, what: str = "value") -> float:
        v = float(value)
        if not (math.isfinite(v) and self.lo < v < self.hi):
            raise ValueError(f"{self.name}: {what} {value!r} is outside the allowed range ({self.lo}, {self.hi})")
        return v


# The tester's calibratable parameters (names as in dem_jax.scenarios.shear_tester.tester_params).
KNOWN = {
    "mu": Parameter("mu", SOFTPLUS, 0.0, 5.0),
    "mu_wall": Parameter("mu_wall", SOFTPLUS, 0.0, 5.0),
    "eps": Parameter("eps", SIGMOID, 0.0, 1.0),
    "eps_wall": Parameter("eps_wall", SIGMOID, 0.0, 1.0),
    "kn": Parameter("kn", LOG, 0.0, math.inf),
    "mu_r": Parameter("mu_r", SOFTPLUS, 0.0, 5.0),
}


@dataclasses.dataclass(frozen=True)
class ParameterSpace:
    """The fitted parameters, in order."""

    params: tuple

    @classmethod
    def of(cls, names: Sequence[str]) -> "ParameterSpace":
        names = list(names)
        if not names:
            raise ValueError("ParameterSpace: fit at least one parameter")
        unknown = [n for n in names if n not in KNOWN]
        if unknown:
            raise ValueError(f"ParameterSpace: unknown parameter(s) {unknown}; known: {sorted(KNOWN)}")
        if len(set(names)) != len(names):
            raise ValueError(f"ParameterSpace: repeated parameter in {names}")
        return cls(tuple(KNOWN[n] for n in names))

    @property
    def names(self) -> tuple:
        return tuple(p.name for p in self.params)

    def __len__(self) -> int:
        return len(self.params)

    def to_unconstrained(self, values: Mapping[str, float]) -> np.ndarray:
        missing = [p.name for p in self.params if p.name not in values]
        if missing:
            raise ValueError(f"ParameterSpace: no value for {missing}")
        return np.array([p.transform.inverse(p.check(values[p.name])) for p in self.params])

    def to_physical(self, u) -> dict:
        """u (P,) -> {name: value} (traced when u is)."""
        return {p.name: p.transform.forward(u[i]) for i, p in enumerate(self.params)}

    def jacobian_diag(self, u) -> np.ndarray:
        """d p_i / d u_i at u (host), to map covariances between the spaces."""
        return np.array([float(jax.grad(p.transform.forward)(jnp.asarray(float(u[i])))) for i, p in enumerate(self.params)])
