"""Ensemble statistics: mean, standard error, Student-t confidence interval, paired t-test.

The Student t distribution comes from the regularised incomplete beta function
(jax.scipy.special.betainc):  P(|T| > t) = I_{nu / (nu + t^2)}(nu / 2, 1 / 2)  for nu degrees
of freedom; its quantile by bisection. Host-side (numpy in, floats out); checked against
scipy.stats in the tests.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
from jax.scipy.special import betainc


def _two_sided_p(t: float, nu: float) -> float:
    with jax.enable_x64(True):
        return float(betainc(0.5 * nu, 0.5, nu / (nu + t * t)))


def t_quantile(q: float, nu: float) -> float:
    """The q-quantile (0.5 < q < 1) of Student's t with nu degrees of freedom."""
    if not 0.5 < q < 1 or not nu > 0:
        raise ValueError(f"t_quantile: need 0.5 < q < 1 and nu > 0; got q={q}, nu={nu}")
    target = 2 * (1 - q)  # two-sided tail probability
    lo, hi = 0.0, 1.0
    while _two_sided_p(hi, nu) > target:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _two_sided_p(mid, nu) > target else (lo, mid)
        if hi - lo < 1e-13 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


@dataclasses.dataclass(frozen=True)
class Summary:
    """mean, standard error of the mean, and the confidence interval (lo, hi) at ``level``."""

    n: int
    mean: float
    sem: float
    lo: float
    hi: float
    level: float


def summarize(x, level: float = 0.95) -> Summary:
    """Mean, standard error and the Student-t confidence interval of ensemble values x (M,)."""
    x = np.asarray(x, np.float64).ravel()
    if len(x) < 2 or not np.all(np.isfinite(x)):
        raise ValueError(f"summarize: need >= 2 finite values; got {len(x)} ({np.sum(~np.isfinite(x))} not finite)")
    mean, sem = float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x)))
    half = t_quantile(0.5 + level / 2, len(x) - 1) * sem
    return Summary(len(x), mean, sem, mean - half, mean + half, level)


@dataclasses.dataclass(frozen=True)
class PairedTest:
    """Paired comparison of two designs on matched members: the mean difference a - b, its
    confidence interval, t and the two-sided p-value."""

    difference: Summary
    t: float
    p: float


def paired_t_test(a, b, level: float = 0.95) -> PairedTest:
    """Paired t-test of a against b (same members, same order)."""
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired_t_test: a and b must pair up member by member; got {a.shape} and {b.shape}")
    d = summarize(a - b, level)
    if d.sem == 0:
        return PairedTest(d, float("inf") if d.mean else 0.0, 0.0 if d.mean else 1.0)
    t = d.mean / d.sem
    return PairedTest(d, t, _two_sided_p(abs(t), len(a) - 1))
