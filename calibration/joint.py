"""Joint calibration: several parameters fitted against several experiments at once.

Each experiment is a :class:`Target`: a model whose ``predict(u)`` returns an

:class:`~calibration.model.Evaluation` (outcomes (M, L) over M ensemble members), the
reference values (L,) with their uncertainties, and a weight. The loss is the weighted sum of
the experiments' chi-squares,

  L(u) = 1/2 sum_e w_e sum_k ((y_ek(u) - y_ref_ek) / s_ek)^2,   s_ek^2 = sigma_ek^2 + sem_ek^2,

with sem the ensemble's standard error at the start (held fixed so the loss does not move
under the optimiser), minimised by Levenberg-Marquardt in the unconstrained space of
:mod:`calibration.transforms` (mu via softplus, eps via sigmoid). The Jacobian is central
differences of the ensemble means (matched members: the same particle sets at u +- h), the
estimator the shear study found unbiased where single-trajectory AD is not (chaos:
calibration/shear.py). 2 P + 1 ensemble runs per experiment per iteration, P parameters.

At the end: the Gauss-Newton covariance of the fitted parameters and, per experiment, its
Fisher information (J_e^T W_e J_e, physical units), which says which experiment pins which
parameter.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

from dem_jax.io import atomic_path

from .transforms import ParameterSpace


@dataclasses.dataclass
class Target:
    """One experiment of a joint fit: ``model.predict(u) -> Evaluation``; ``reference`` and
    ``sigma`` (L,) in the outcome's units; ``labels`` (L,) name the outcomes."""

    name: str
    model: object
    reference: np.ndarray
    sigma: np.ndarray
    weight: float = 1.0
    labels: tuple = ()
    units: str = "-"

    def __post_init__(self):
        self.reference = np.atleast_1d(np.asarray(self.reference, float))
        self.sigma = np.broadcast_to(np.asarray(self.sigma, float), self.reference.shape).copy()
        if not np.all(np.isfinite(self.reference)) or not np.all(np.isfinite(self.sigma)):
            raise ValueError(f"Target {self.name!r}: reference and sigma must be finite")
        if np.any(self.sigma < 0):
            raise ValueError(f"Target {self.name!r}: sigma must be >= 0")
        if not self.weight > 0:
            raise ValueError(f"Target {self.name!r}: weight must be > 0; got {self.weight}")
        if not self.labels:
            self.labels = tuple(f"{self.name}[{k}]" for k in range(len(self.reference)))


@dataclasses.dataclass(frozen=True)
class JointSettings:
    """max_iterations: Levenberg-Marquardt iterations (each 2P + 1 runs per experiment, plus
    retries); fd_step: the central-difference step in physical units (0.05 in mu or eps;
    a fixed step in u would shrink to +-0.009 in eps near 0.9, under the ensemble noise);
    damping: the initial LM lambda
    (scaled by diag(J^T J)), times 4 after a step that raised the loss (up to ``retries``
    times: the step then shrinks towards a short gradient step) and / 3 after one that lowered
    it; max_step: the largest |du| per parameter and iteration; stop when an accepted step has
    every |du| < tol_u, or when no retry lowers the loss (the noise floor of the ensemble)."""

    max_iterations: int = 8
    fd_step: float = 0.05
    damping: float = 1e-2
    max_step: float = 0.5
    tol_u: float = 0.01
    retries: int = 8

    def __post_init__(self):
        if self.max_iterations < 1 or not self.fd_step > 0 or not self.damping > 0 or not self.max_step > 0 \
                or not self.tol_u > 0 or self.retries < 0:
            raise ValueError(f"JointSettings: invalid {self}")


@dataclasses.dataclass
class JointFit:
    """The result: ``values`` (physical), ``sigma`` (1-sigma, physical), ``covariance``
    (P, P) physical, ``information`` {experiment: (P, P) Fisher information, physical},
    ``history`` (one dict per iteration), ``stop_reason``, ``runs`` (ensemble predictions),
    ``wall_time`` [s]."""

    names: tuple
    values: dict
    sigma: dict
    covariance: np.ndarray
    information: dict
    history: list
    stop_reason: str
    runs: int
    wall_time: float
    predictions: dict


def _means(evals):
    return [np.asarray(ev.mean, float) for ev in evals]


def residuals(targets: Sequence[Target], means, scales) -> np.ndarray:
    """The stacked weighted residual vector sqrt(w_e) (y - y_ref) / s."""
    return np.concatenate([math.sqrt(t.weight) * (m - t.reference) / s for t, m, s in zip(targets, means, scales)])


def fit_joint(targets: Sequence[Target], space: ParameterSpace, start: Mapping[str, float],
              settings: JointSettings = JointSettings(), on_iteration: Optional[Callable] = None) -> JointFit:
    """Levenberg-Marquardt on the joint loss (module doc) from ``start`` (physical values)."""
    t0 = time.perf_counter()
    targets = list(targets)
    if not targets:
        raise ValueError("fit_joint: give at least one Target")
    n_p = len(space)
    runs = 0

    def predict(u):
        nonlocal runs
        evals = [t.model.predict(u) for t in targets]
        runs += len(targets)
        for t, ev in zip(targets, evals):
            if np.shape(ev.mean) != t.reference.shape:
                raise ValueError(f"Target {t.name!r}: the model gives {np.shape(ev.mean)} outcomes, the reference "
                                 f"{t.reference.shape}")
            if not np.all(np.isfinite(ev.mean)):
                raise FloatingPointError(f"Target {t.name!r}: non-finite prediction at {space.to_physical(u)}")
        return evals

    u = space.to_unconstrained(start)
    evals = predict(u)
    scales = [np.sqrt(t.sigma**2 + np.nan_to_num(ev.sem, nan=0.0) ** 2) for t, ev in zip(targets, evals)]
    for t, s in zip(targets, scales):
        if np.any(s == 0):
            raise ValueError(f"Target {t.name!r}: zero uncertainty (sigma = 0 and one member); give sigma > 0")
    r = residuals(targets, _means(evals), scales)
    lam = settings.damping
    history, stop = [], f"max_iterations={settings.max_iterations} reached"
    jac = None
    for it in range(settings.max_iterations):
        cols = []
        du_fd = np.minimum(settings.fd_step / space.jacobian_diag(u), 1.0)  # the same physical step everywhere
        for p in range(n_p):
            e = np.zeros(n_p)
            e[p] = du_fd[p]
            rp = residuals(targets, _means(predict(u + e)), scales)
            rm = residuals(targets, _means(predict(u - e)), scales)
            cols.append((rp - rm) / (2 * du_fd[p]))
        jac = np.stack(cols, axis=1)  # (K, P) d r / d u
        loss = 0.5 * float(r @ r)
        history.append({"iteration": it, "u": u.tolist(), "values": {k: float(v) for k, v in space.to_physical(u).items()},
                        "loss": loss, "lambda": lam, "means": [m.tolist() for m in _means(evals)],
                        "wall_time": time.perf_counter() - t0, "runs": runs})
        if on_iteration is not None:
            on_iteration(history[-1])
        jtj, g = jac.T @ jac, jac.T @ r
        accepted = False
        for _ in range(settings.retries + 1):
            du = -np.linalg.solve(jtj + lam * np.diag(np.maximum(np.diag(jtj), 1e-12)), g)
            du = np.clip(du, -settings.max_step, settings.max_step)
            trial = predict(u + du)
            r_trial = residuals(targets, _means(trial), scales)
            if 0.5 * float(r_trial @ r_trial) < loss:
                u, evals, r, accepted = u + du, trial, r_trial, True
                lam = max(lam / 3, 1e-6)
                break
            lam *= 4
        if not accepted:
            stop = f"no step lowered the loss after {settings.retries + 1} tries (lambda = {lam:.3g})"
            break
        if np.max(np.abs(du)) < settings.tol_u and lam < 1.0:  # a short step that was not just damped short
            stop = f"converged: |du| < {settings.tol_u}"
            break
    # the final point; the covariance and information use the Jacobian of the last iteration
    # (at the point the final step started from: the step is short there)
    loss = 0.5 * float(r @ r)
    history.append({"iteration": len(history), "u": u.tolist(),
                    "values": {k: float(v) for k, v in space.to_physical(u).items()}, "loss": loss, "lambda": lam,
                    "means": [m.tolist() for m in _means(evals)], "wall_time": time.perf_counter() - t0,
                    "runs": runs, "final": True})
    dp_du = space.jacobian_diag(u)
    jac_phys = jac / dp_du[None, :]
    cov = np.linalg.pinv(jac_phys.T @ jac_phys)
    info, k0 = {}, 0
    for t in targets:
        k1 = k0 + len(t.reference)
        info[t.name] = jac_phys[k0:k1].T @ jac_phys[k0:k1]
        k0 = k1
    values = {k: float(v) for k, v in space.to_physical(u).items()}
    return JointFit(names=space.names, values=values, sigma={n: float(math.sqrt(max(cov[i, i], 0.0)))
                                                             for i, n in enumerate(space.names)},
                    covariance=cov, information=info, history=history, stop_reason=stop, runs=runs,
                    wall_time=time.perf_counter() - t0,
                    predictions={t.name: m.tolist() for t, m in zip(targets, _means(evals))})


def write_history(path, fit: JointFit, targets: Sequence[Target], meta: Mapping = ()) -> None:
    """HDF5: the references, the iterations (values, loss, lambda, predicted means), the fit."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for k, v in dict(meta).items():
                f.attrs[k] = v if isinstance(v, (int, float, str)) else str(v)
            f.attrs["parameters"] = ",".join(fit.names)
            f.attrs["stop_reason"] = fit.stop_reason
            for i, t in enumerate(targets):
                g = f.create_group(f"targets/{t.name}")
                g.attrs["units"], g.attrs["weight"] = t.units, t.weight
                g.create_dataset("reference", data=t.reference)
                g.create_dataset("sigma", data=t.sigma)
                g.create_dataset("predicted", data=np.asarray([h["means"][i] for h in fit.history], float))
            it = f.create_group("iterations")
            it.create_dataset("values", data=np.asarray([[h["values"][n] for n in fit.names] for h in fit.history]))
            it.create_dataset("loss", data=np.asarray([h["loss"] for h in fit.history]))
            it.create_dataset("wall_time", data=np.asarray([h["wall_time"] for h in fit.history])).attrs["units"] = "s"
            f.create_dataset("covariance", data=fit.covariance)
