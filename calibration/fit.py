"""Fitting loops: Adam (optax) in the unconstrained space, stopping rules, multi-start,
an HDF5 history, the secant polish of the estimate, its uncertainty (Gauss-Newton, or the
sandwich covariance for correlated load states), and a sensitivity report.

Loss (chi-square with per-point uncertainties), over the reference's outcomes y_k (the
shear tester's nu per load state, :mod:`calibration.reference`):
  L(u) = 1/2 sum_k ((y_k(u) - y_ref_k) / s_k)^2,  s_k^2 = sigma_ref_k^2 + sem_k^2
where sem_k is the ensemble's standard error of y_k at the start point (held fixed during
a fit so that the loss does not move under the optimiser).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Optional, Sequence

import numpy as np
import optax

from dem_jax.io import atomic_path

from .model import Evaluation, members_mean
from .reference import ReferenceData


@dataclasses.dataclass(frozen=True)
class FitSettings:
    """max_iterations per start; learning_rate [u units] of Adam, times ``decay`` per
    iteration; stop when every |du| < tol_u for ``patience`` iterations in a row."""

    max_iterations: int = 12
    learning_rate: float = 0.15
    decay: float = 0.9
    tol_u: float = 0.01
    patience: int = 2

    def __post_init__(self):
        if self.max_iterations < 1 or self.learning_rate <= 0 or not 0 < self.decay <= 1 or self.tol_u <= 0 or self.patience < 1:
            raise ValueError(f"FitSettings: invalid {self}")


def chi2(mean, ref: ReferenceData, scale):
    r = (np.asarray(mean) - ref.values) / scale
    return 0.5 * float(np.sum(r * r)), r


def loss_gradient(ev: Evaluation, ref: ReferenceData, scale):
    """(loss, dL/du (P,)) with the ensemble-mean Jacobian."""
    loss, r = chi2(ev.mean, ref, scale)
    return loss, np.einsum("k,kp->p", r / scale, ev.jac_mean)


@dataclasses.dataclass
class StartRecord:
    """One start's history (arrays over iterations)."""

    start: dict
    u: list = dataclasses.field(default_factory=list)
    loss: list = dataclasses.field(default_factory=list)
    grad: list = dataclasses.field(default_factory=list)
    outcomes: list = dataclasses.field(default_factory=list)
    sem: list = dataclasses.field(default_factory=list)
    lr: list = dataclasses.field(default_factory=list)
    wall: list = dataclasses.field(default_factory=list)
    stop_reason: str = ""
    best_evaluation: Optional[Evaluation] = None  # the Evaluation (with Jacobian) at the lowest loss

    @property
    def best(self) -> int:
        return int(np.argmin(self.loss))


def fit_one(model, ref: ReferenceData, start: dict, scale, settings: FitSettings, on_iteration: Optional[Callable] = None,
            t0: Optional[float] = None) -> StartRecord:
    """Adam from ``start`` (physical values of the fitted parameters)."""
    t0 = time.perf_counter() if t0 is None else t0
    u = model.space.to_unconstrained(start)
    schedule = optax.exponential_decay(settings.learning_rate, transition_steps=1, decay_rate=settings.decay)
    opt = optax.adam(schedule)
    opt_state = opt.init(u)
    rec = StartRecord(dict(start))
    calm = 0
    for it in range(settings.max_iterations):
        ev = model.evaluate(u)
        loss, g = loss_gradient(ev, ref, scale)
        if not rec.loss or loss < min(rec.loss):
            rec.best_evaluation = ev
        rec.u.append(u.copy())
        rec.loss.append(loss)
        rec.grad.append(g)
        rec.outcomes.append(ev.mean)
        rec.sem.append(ev.sem)
        rec.lr.append(float(schedule(it)))
        rec.wall.append(time.perf_counter() - t0)
        if on_iteration is not None:
            on_iteration(rec)
        if not np.all(np.isfinite(g)):
            rec.stop_reason = f"non-finite gradient at iteration {it}"
            break
        updates, opt_state = opt.update(g, opt_state, u)
        du = np.asarray(updates)
        u = u + du
        calm = calm + 1 if np.max(np.abs(du)) < settings.tol_u else 0
        if calm >= settings.patience:
            rec.stop_reason = f"converged: |du| < {settings.tol_u} for {settings.patience} iterations"
            break
    else:
        rec.stop_reason = f"max_iterations={settings.max_iterations} reached"
    return rec


def fit_secant(model, ref: ReferenceData, start: dict, scale, settings: FitSettings,
               on_iteration: Optional[Callable] = None, t0: Optional[float] = None, step: float = 0.15,
               max_step: float = 0.6) -> StartRecord:
    """Gauss-Newton from ``start`` on secant Jacobians, for models without a tangent: each
    iteration evaluates the ensemble at u and its :class:`Secant` (2 P + 1 runs) and steps
    to the least-squares point of the response surface, |du| <= a trust radius (``max_step``
    in u, halved after a step that raised the loss, the step then taken again from the best
    point). Stops when every |du| < max(tol_u, step / 3), a step well inside the secant's
    reach (below it the chaotic jitter of the ensemble mean decides the loss, and
    :func:`polish_until_inside` takes over), or after ``max_iterations``."""
    t0 = time.perf_counter() if t0 is None else t0
    u = model.space.to_unconstrained(start)
    rec = StartRecord(dict(start))
    radius, best_u = max_step, None
    for it in range(settings.max_iterations):
        ev = model.predict(u)
        sec = secant(model, u, step)
        loss, r = chi2(ev.mean, ref, scale)
        if not rec.loss or loss < min(rec.loss):
            rec.best_evaluation, best_u = ev, u
        else:
            radius *= 0.5
        rec.u.append(u.copy())
        rec.loss.append(loss)
        rec.grad.append(np.einsum("k,kp->p", r / scale, sec.jac))
        rec.outcomes.append(ev.mean)
        rec.sem.append(ev.sem)
        rec.lr.append(radius)
        rec.wall.append(time.perf_counter() - t0)
        if on_iteration is not None:
            on_iteration(rec)
        a = sec.jac / scale[:, None]  # the secant at u, the step from the best point
        du = np.linalg.lstsq(a, (ref.values - rec.best_evaluation.mean) / scale, rcond=None)[0]
        du = np.clip(du, -radius, radius)
        tol = max(settings.tol_u, step / 3)
        if np.max(np.abs(du)) < tol:
            rec.stop_reason = f"converged: |du| < {tol:.3g}"
            break
        u = best_u + du
    else:
        rec.stop_reason = f"max_iterations={settings.max_iterations} reached"
    return rec


@dataclasses.dataclass(frozen=True)
class Secant:
    """Central differences of the ensemble-mean nu at u over +-step along each axis of u:
    jac (L, P) and its standard error se (L, P) from the members' paired differences, and
    nu_sum (L,), the sum of the 2 P ensemble means it evaluated (for :func:`polish`)."""

    u: np.ndarray
    step: float
    jac: np.ndarray
    se: np.ndarray
    nu_sum: np.ndarray


def secant(model, u, step: float = 0.15) -> Secant:
    """The :class:`Secant` at u (2 P evaluations of the ensemble)."""
    u = np.asarray(u, float)
    cols, ses, total = [], [], 0.0
    for p in range(len(u)):
        e = np.zeros(len(u))
        e[p] = step
        up, down = model.predict(u + e).outcomes, model.predict(u - e).outcomes  # (M, L), paired members
        mean, se = members_mean((up - down) / (2 * step))
        cols.append(mean)
        ses.append(se)
        total = total + up.mean(0) + down.mean(0)
    return Secant(u, step, np.stack(cols, axis=1), np.stack(ses, axis=1), np.asarray(total))


def fd_jacobian(model, u, step: float = 0.15) -> tuple:
    """(jac (L, P), se (L, P)): central differences of the ensemble-mean nu in u (2 P
    evaluations of the ensemble) and their standard errors from the members' paired
    differences. The secant over +-step (0.15 in u is about +-0.1 in mu) is what the
    covariance needs; the truncated-memory AD Jacobian is biased low (calibration.shear).
    A slope within 2 se of zero is indistinguishable from the chaotic scatter."""
    s = secant(model, u, step)
    return s.jac, s.se


def polish(sec: Secant, centre_nu, ref: ReferenceData, scale) -> np.ndarray:
    """The final estimate: one Gauss-Newton step on the local response surface that the
    secant's evaluations define, u + du, du clipped to +-step (the surface's extent).

    The surface is linear, nu(u + d) = nu_bar + jac d, with nu_bar the mean of the 2 P + 1
    ensemble means (centre_nu (L,) at u and the 2 P of the secant), its least-squares
    intercept for this symmetric design: it averages the chaotic jaggedness of the loss on
    scales below the step, on which the lowest-loss iterate of the loop sits at random."""
    nu_bar = (np.asarray(centre_nu) + sec.nu_sum) / (2 * len(sec.u) + 1)
    a = sec.jac / scale[:, None]
    du = np.linalg.lstsq(a, (ref.values - nu_bar) / scale, rcond=None)[0]
    return sec.u + np.clip(du, -sec.step, sec.step)


def scale_of(ev: Evaluation, ref: ReferenceData) -> np.ndarray:
    """s_k = sqrt(sigma_ref_k^2 + sem_k^2), the loss's per-point scale at an evaluation."""
    return np.sqrt(ref.sigma**2 + np.nan_to_num(ev.sem, nan=0.0) ** 2)


@dataclasses.dataclass
class Polished:
    """The outcome of :func:`polish_until_inside`: the estimate u and its evaluation ev, the
    last secant (its Jacobian is taken within step / 3 of u), and the path of centres."""

    u: np.ndarray
    ev: Evaluation
    secant: Secant
    path: list


def polish_until_inside(model, u, ev: Evaluation, ref: ReferenceData, max_steps: int = 3,
                        step: float = 0.15) -> Polished:
    """Repeat :func:`polish` from (u, ev), a secant around each new centre, until a step stays
    well inside the surface (every |du| < step / 3) or after ``max_steps``. One step from a
    centre 0.09 above the truth fell 0.05 short on the tester (nu(mu) is convex there, so the
    secant's slope is steeper than the slope between the centre and the optimum); the next
    steps, on surfaces around the new centres, close that. Cost: 2 P + 1 ensemble runs a step."""
    path = [np.asarray(u, float)]
    for _ in range(max_steps):
        sec = secant(model, u, step)
        u_new = polish(sec, ev.mean, ref, scale_of(ev, ref))
        moved = float(np.max(np.abs(u_new - u)))
        u, ev = u_new, model.predict(u_new)
        path.append(u)
        if moved < step / 3:
            break
    return Polished(u, ev, sec, path)


def covariance(jac, scale) -> np.ndarray:
    """Gauss-Newton covariance (J^T W J)^-1, W = diag(1 / scale^2); pinv when singular.
    Right when the errors of the load states are independent with variances scale^2."""
    a = jac / scale[:, None]
    return np.linalg.pinv(a.T @ a)


def error_covariance(members_nu, ref_sigma) -> np.ndarray:
    """(L, L) covariance of nu_model - nu_ref: the ensemble mean's (the members' sample
    covariance / M) plus the reference's, sigma_ref with the members' correlation between
    load states. One sample carries its packing from load state to state, so its nu are
    correlated (mean pairwise correlation 0.2 - 0.4 over 24 samples of the tester,
    experiments/shear_nu_scan.py); the reference file gives sigmas only,
    and a physical test runs its load states on one sample too, so it gets the same
    correlation. members_nu (M, L), M >= 2; ref_sigma (L,)."""
    x = np.asarray(members_nu, float)
    c_model = np.atleast_2d(np.cov(x, rowvar=False)) / x.shape[0]
    sd = np.sqrt(np.diag(c_model))
    corr = np.where(np.outer(sd, sd) > 0, c_model / np.where(sd > 0, np.outer(sd, sd), 1.0), 0.0)
    np.fill_diagonal(corr, 1.0)
    sigma = np.asarray(ref_sigma, float)
    return c_model + corr * np.outer(sigma, sigma)


def sandwich_covariance(jac, scale, error_cov) -> np.ndarray:
    """Covariance of the weighted least-squares estimate (weights 1 / scale^2, Jacobian jac
    (L, P)) when the errors have covariance error_cov (L, L): G C G^T with
    G = (J^T W J)^-1 J^T W. Equals :func:`covariance` when error_cov = diag(scale^2); with
    positively correlated load states it is larger (the states do not average out)."""
    w = 1.0 / np.asarray(scale, float) ** 2
    g = covariance(jac, scale) @ (np.asarray(jac).T * w)
    return g @ np.asarray(error_cov) @ g.T


def sensitivity_report(jac_phys, se_phys, names, values, scale) -> list:
    """Per parameter: d y_k / d p with its standard error, whether any outcome's slope is
    significant (> 2 se), and sigma_alone, the 1-sigma the test alone would give the
    parameter with the others known, (sum_k (d y_k / d p / s_k)^2)^-1/2. ``identifiable``:
    a significant slope and sigma_alone under 20 % of the value."""
    rows = []
    for j, name in enumerate(names):
        col, se = jac_phys[:, j], se_phys[:, j]
        significant = bool(np.any(np.abs(col) > 2 * se))
        info = float(np.sum((col / scale) ** 2))
        sigma_alone = 1.0 / math.sqrt(info) if info > 0 else math.inf
        rel = sigma_alone / abs(values[name]) if values[name] else math.inf
        rows.append({
            "parameter": name, "value": float(values[name]), "dy_dp": col.tolist(), "dy_dp_se": se.tolist(),
            "significant": significant, "sigma_alone": sigma_alone, "relative_sigma_alone": rel,
            "identifiable": bool(significant and rel < 0.2),
        })
    return rows


def write_history(path, records: Sequence[StartRecord], names, ref: ReferenceData, meta: dict) -> None:
    """HDF5: one group per start (iteration arrays, units in attributes), atomically."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for k, v in meta.items():
                f.attrs[k] = v if isinstance(v, (int, float, str)) else str(v)
            f.attrs["parameters"] = ",".join(names)
            fmt = ref.format
            f.create_dataset(f"reference/{fmt.condition.name}", data=np.asarray(ref.conditions)).attrs["units"] = \
                fmt.condition.unit
            for k, col in enumerate(fmt.outcomes):
                f.create_dataset(f"reference/{col.name}", data=ref.rows(ref.values)[:, k]).attrs["units"] = col.unit
                f.create_dataset(f"reference/{col.name}_sigma", data=ref.rows(ref.sigma)[:, k]).attrs["units"] = col.unit
            f.create_dataset("reference/labels", data=np.array(ref.labels, dtype=h5py.string_dtype()))
            for i, rec in enumerate(records):
                g = f.create_group(f"start_{i}")
                g.attrs["stop_reason"] = rec.stop_reason
                for k, v in rec.start.items():
                    g.attrs[f"start_{k}"] = float(v)
                if not rec.loss:
                    continue
                g.create_dataset("u", data=np.asarray(rec.u)).attrs["units"] = "unconstrained"
                g.create_dataset("loss", data=np.asarray(rec.loss)).attrs["units"] = "-"
                g.create_dataset("grad", data=np.asarray(rec.grad)).attrs["units"] = "1/u"
                g.create_dataset("outcomes", data=np.asarray(rec.outcomes)).attrs["units"] = "as reference/labels"
                g.create_dataset("outcomes_sem", data=np.asarray(rec.sem)).attrs["units"] = "as reference/labels"
                g.create_dataset("learning_rate", data=np.asarray(rec.lr))
                g.create_dataset("wall_time", data=np.asarray(rec.wall)).attrs["units"] = "s"


def start_scale(model, ref: ReferenceData, u) -> np.ndarray:
    """s_k = sqrt(sigma_ref^2 + sem_k^2) from one forward evaluation at u."""
    ev = model.predict(u)
    return scale_of(ev, ref), ev


__all__ = ["FitSettings", "StartRecord", "fit_one", "fit_secant", "Secant", "secant", "fd_jacobian", "polish", "Polished",
           "polish_until_inside", "scale_of", "covariance", "error_covariance", "sandwich_covariance",
           "sensitivity_report", "write_history", "start_scale", "chi2", "loss_gradient", "members_mean"]
