"""Calibration methods on one loss, each under a budget of simulator runs, for the
calibration race (``benchmarks/calibration_race.py``).

Every method minimises the same :class:`Objective` (the chi-square of the ensemble-mean
outcome against a reference, :func:`calibration.fit.chi2`, with a fixed scale) over a box in
the unconstrained space u, from a start u0, and records every evaluation in the objective's
:class:`Trace`. A method stops at its own convergence rule or when the next evaluation would
exceed the budget (:class:`BudgetSpent`).

Derivative-driven: :func:`adam` (Adam on the gradient of the loss from the model's tangent
Jacobian, the job's loop), :func:`gauss_newton` (Levenberg-Marquardt steps in a trust region,
on the tangent Jacobian or on central finite differences of the ensemble mean). Gradient-free:
:func:`cma_es` (the ``cma`` package), :func:`nelder_mead` (``scipy.optimize``),
:func:`bayesian` (Gaussian-process Bayesian optimisation, the ``bayesian-optimization``
package).

A simulator run is one forward run of one member: a forward evaluation of an M-member ensemble
costs M runs, a tangent evaluation M (1 + P) (its P tangents counted as one run each, as
:mod:`calibration.estimators` counts them; on the shear tester it measures 2.5x a forward
evaluation at P = 1 and 5.4x at P = 4). The trace keeps the wall time too.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import numpy as np
import optax

from .fit import chi2
from .model import Evaluation
from .reference import ReferenceData


class BudgetSpent(Exception):
    """The next evaluation would take the runs past the objective's budget."""


@dataclasses.dataclass
class Trace:
    """Every evaluation of one method's run: u (P,), loss, cumulative simulator runs and wall
    time [s] after it."""

    method: str
    u: list = dataclasses.field(default_factory=list)
    loss: list = dataclasses.field(default_factory=list)
    runs: list = dataclasses.field(default_factory=list)
    wall: list = dataclasses.field(default_factory=list)
    stop_reason: str = ""

    def best_so_far(self) -> np.ndarray:
        """(E,) index of the lowest-loss evaluation up to each evaluation (the estimate a user
        of the method holds at that point)."""
        loss = np.asarray(self.loss)
        best = np.minimum.accumulate(loss)
        return np.array([int(np.flatnonzero(loss[: i + 1] == best[i])[0]) for i in range(len(loss))])

    def best(self) -> tuple:
        """(u, loss) of the lowest-loss evaluation."""
        i = int(np.argmin(self.loss))
        return np.asarray(self.u[i]), float(self.loss[i])


class Objective:
    """L(u) = 1/2 sum_k ((nu_k(u) - nu_ref_k) / scale_k)^2 of ``model`` (an
    :class:`~calibration.model.EnsembleModel`), on the box lo <= u <= hi, counting simulator
    runs (:meth:`cost` per evaluation) against ``budget_runs``."""

    def __init__(self, model, ref: ReferenceData, scale, lo, hi, budget_runs: int, method: str):
        self.model, self.ref, self.scale = model, ref, np.asarray(scale, float)
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        if self.lo.shape != self.hi.shape or not np.all(self.lo < self.hi):
            raise ValueError(f"Objective: the box needs lo < hi in every coordinate (lo={self.lo}, hi={self.hi})")
        if budget_runs < model.n_members:
            raise ValueError(f"budget_runs={budget_runs}: less than one evaluation ({model.n_members} runs)")
        self.budget_runs = int(budget_runs)
        self.trace = Trace(method)
        self.runs = 0
        self._t0 = time.perf_counter()

    @property
    def dim(self) -> int:
        return len(self.lo)

    def clip(self, u) -> np.ndarray:
        return np.clip(np.asarray(u, float), self.lo, self.hi)

    def cost(self, jacobian: bool) -> int:
        """Simulator runs of one evaluation: M, or M (1 + P) with the tangents."""
        return self.model.n_members * (1 + self.dim if jacobian else 1)

    def _spend(self, jacobian: bool):
        if self.runs + self.cost(jacobian) > self.budget_runs:
            raise BudgetSpent()
        self.runs += self.cost(jacobian)

    def _record(self, u, loss):
        self.trace.u.append(np.asarray(u, float).copy())
        self.trace.loss.append(float(loss))
        self.trace.runs.append(self.runs)
        self.trace.wall.append(time.perf_counter() - self._t0)

    def evaluation(self, u, jacobian: bool = False) -> tuple:
        """(loss, Evaluation) at u (clipped to the box); with ``jacobian`` the model's tangent
        Jacobian too (``model.evaluate``)."""
        u = self.clip(u)
        self._spend(jacobian)
        ev: Evaluation = self.model.evaluate(u) if jacobian else self.model.predict(u)
        loss, _ = chi2(ev.mean, self.ref, self.scale)
        self._record(u, loss)
        return loss, ev

    def loss(self, u) -> float:
        return self.evaluation(u)[0]

    def residual(self, ev: Evaluation) -> np.ndarray:
        """(L,) weighted residuals (nu - nu_ref) / scale."""
        return (np.asarray(ev.mean) - self.ref.values) / self.scale


def adam(obj: Objective, u0, learning_rate: float = 0.3, decay: float = 0.9, tol_u: float = 0.01,
         patience: int = 2, seed: int = 0) -> Trace:
    """Adam (optax) on dL/du = J^T W r with the model's tangent Jacobian; the step size
    decays by ``decay`` per iteration; stops when every |du| < tol_u ``patience`` times in a row."""
    del seed  # deterministic
    schedule = optax.exponential_decay(learning_rate, transition_steps=1, decay_rate=decay)
    opt = optax.adam(schedule)
    u = obj.clip(u0)
    state = opt.init(u)
    calm = 0
    try:
        while True:
            _, ev = obj.evaluation(u, jacobian=True)
            g = np.einsum("k,kp->p", obj.residual(ev) / obj.scale, ev.jac_mean)
            if not np.all(np.isfinite(g)):
                obj.trace.stop_reason = "non-finite gradient"
                break
            du, state = opt.update(g, state, u)
            u_new = obj.clip(u + np.asarray(du))
            calm = calm + 1 if np.max(np.abs(u_new - u)) < tol_u else 0
            u = u_new
            if calm >= patience:
                obj.trace.stop_reason = f"converged: |du| < {tol_u} for {patience} iterations"
                break
    except BudgetSpent:
        obj.trace.stop_reason = "budget spent"
    return obj.trace


def _fd_jacobian(obj: Objective, u, h: float) -> np.ndarray:
    """(L, P) central differences of the ensemble mean over +-h along each axis (2 P evaluations)."""
    cols = []
    for p in range(obj.dim):
        e = np.zeros(obj.dim)
        e[p] = h
        up, down = obj.evaluation(u + e)[1], obj.evaluation(u - e)[1]
        cols.append((np.asarray(up.mean) - np.asarray(down.mean)) / (2 * h))
    return np.stack(cols, axis=1)


def gauss_newton(obj: Objective, u0, jacobian: str = "fd", h: float = 0.15, radius: float = 0.5,
                 tol_u: float = 0.02, seed: int = 0) -> Trace:
    """Levenberg-Marquardt on the weighted residuals r(u) = (nu(u) - nu_ref) / scale:
    du = -(A^T A + lam diag(A^T A))^-1 A^T r with A = J / scale, clipped to a trust region of
    ``radius`` in u. ``jacobian``: "fd" (central differences over +-h, 2 P evaluations; a
    secant that averages the loss's jaggedness on scales below h) or "tangent" (the model's
    forward-mode Jacobian, one evaluation). A step that raises the loss is refused and lam
    grows 10x; an accepted step shrinks it 3x. Stops when an accepted step is below tol_u."""
    del seed  # deterministic
    if jacobian not in ("fd", "tangent"):
        raise ValueError(f"gauss_newton: jacobian={jacobian!r}; use 'fd' or 'tangent'")
    lam = 1e-3
    u = obj.clip(u0)
    try:
        loss, ev = obj.evaluation(u, jacobian=jacobian == "tangent")
        while True:
            jac = ev.jac_mean if jacobian == "tangent" else _fd_jacobian(obj, u, h)
            a = jac / obj.scale[:, None]
            r = obj.residual(ev)
            ata = a.T @ a
            while True:
                du = -np.linalg.solve(ata + lam * np.diag(np.diag(ata) + 1e-12), a.T @ r)
                du = du * min(1.0, radius / max(np.max(np.abs(du)), 1e-300))
                u_new = obj.clip(u + du)
                loss_new, ev_new = obj.evaluation(u_new, jacobian=jacobian == "tangent")
                if loss_new < loss:
                    lam = max(lam / 3.0, 1e-6)
                    break
                lam *= 10.0
                if lam > 1e4:
                    obj.trace.stop_reason = "no step lowers the loss (lam > 1e4)"
                    return obj.trace
            moved = float(np.max(np.abs(u_new - u)))
            u, loss, ev = u_new, loss_new, ev_new
            if moved < tol_u:
                obj.trace.stop_reason = f"converged: step {moved:.3g} < {tol_u}"
                break
    except BudgetSpent:
        obj.trace.stop_reason = "budget spent"
    return obj.trace


def cma_es(obj: Objective, u0, sigma0: float = 0.3, seed: int = 0, popsize: Optional[int] = None) -> Trace:
    """CMA-ES (``cma``) from mean u0 with step sigma0 in u, bounded to the box; the
    population's members one evaluation each. In one dimension ``cma``'s bound handling fails
    (its per-coordinate step limit needs two), so there the objective's clip to the box
    stands in for it."""
    import cma

    opts = {"seed": seed + 1, "verbose": -9, "tolx": 1e-3, "tolfun": 1e-3}
    if obj.dim > 1:
        opts["bounds"] = [list(obj.lo), list(obj.hi)]
    if popsize:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(obj.clip(u0)), sigma0, opts)
    try:
        while not es.stop():
            xs = es.ask()
            es.tell(xs, [obj.loss(x) for x in xs])
        obj.trace.stop_reason = f"converged: {dict(es.stop())}"
    except BudgetSpent:
        obj.trace.stop_reason = "budget spent"
    return obj.trace


def nelder_mead(obj: Objective, u0, step: float = 0.3, seed: int = 0) -> Trace:
    """Nelder-Mead (``scipy.optimize.minimize``) from the simplex u0, u0 + step e_i, bounded
    to the box; stops at xatol = 0.01, fatol = 0.01."""
    from scipy.optimize import minimize

    del seed  # deterministic
    u0 = obj.clip(u0)
    simplex = np.vstack([u0] + [obj.clip(u0 + step * e) for e in np.eye(obj.dim)])
    try:
        res = minimize(obj.loss, u0, method="Nelder-Mead", bounds=list(zip(obj.lo, obj.hi)),
                       options={"initial_simplex": simplex, "xatol": 0.01, "fatol": 0.01, "maxfev": 10**6})
        obj.trace.stop_reason = f"converged: {res.message}"
    except BudgetSpent:
        obj.trace.stop_reason = "budget spent"
    return obj.trace


def bayesian(obj: Objective, u0, seed: int = 0, initial: Optional[int] = None, noise: float = 1e-2) -> Trace:
    """Bayesian optimisation (``bayes_opt``): a Gaussian process on the loss over the box
    with expected improvement; u0 and ``initial`` (default 2 P) random points of the box
    first. ``noise``: the GP's variance added to its diagonal, relative to the normalised
    loss (the loss is jagged on small scales)."""
    from bayes_opt import BayesianOptimization, acquisition

    names = [f"u{i}" for i in range(obj.dim)]
    bo = BayesianOptimization(f=None, pbounds={n: (float(a), float(b)) for n, a, b in zip(names, obj.lo, obj.hi)},
                              acquisition_function=acquisition.ExpectedImprovement(xi=0.01),
                              random_state=seed, verbose=0, allow_duplicate_points=True)
    bo.set_gp_params(alpha=noise, normalize_y=True)
    rng = np.random.default_rng(seed)
    first = [obj.clip(u0)] + [rng.uniform(obj.lo, obj.hi) for _ in range(2 * obj.dim if initial is None else initial)]
    try:
        for x in first:
            bo.register(dict(zip(names, map(float, x))), -obj.loss(x))
        while True:
            x = bo.suggest()
            u = np.array([x[n] for n in names])
            bo.register(x, -obj.loss(u))
    except BudgetSpent:
        obj.trace.stop_reason = "budget spent"
    return obj.trace


METHODS = {
    "adam (tangent)": adam,
    "gauss-newton (tangent)": lambda obj, u0, seed=0: gauss_newton(obj, u0, jacobian="tangent"),
    "gauss-newton (finite differences)": lambda obj, u0, seed=0: gauss_newton(obj, u0, jacobian="fd"),
    "cma-es": cma_es,
    "nelder-mead": nelder_mead,
    "bayesian optimisation": bayesian,
}


def mahalanobis2(u, u_true, cov) -> float:
    """(u - u_true)^T cov^-1 (u - u_true) (pinv where cov is singular)."""
    d = np.asarray(u, float) - np.asarray(u_true, float)
    return float(d @ np.linalg.pinv(np.atleast_2d(cov)) @ d)


__all__ = ["BudgetSpent", "Trace", "Objective", "adam", "gauss_newton", "cma_es", "nelder_mead", "bayesian",
           "METHODS", "mahalanobis2"]
