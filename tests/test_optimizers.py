"""The calibration race's methods on a smooth problem where the optimum is known: each
finds it under its budget, counts runs as the model does, and stops at the budget."""

import numpy as np
import pytest

from calibration import optimizers as opt
from calibration.model import Evaluation
from calibration.reference import ReferenceData

U_TRUE = np.array([0.4, -0.3])


class ToyModel:
    """nu_k(u) = c_k + tanh(B (u - U_TRUE))_k + member offsets (common to every evaluation,
    so the mean is smooth); the exact Jacobian per member. L = 4 outputs, P = 2."""

    n_members = 3

    def __init__(self):
        self.b = np.array([[1.0, 0.3], [0.5, -0.8], [0.2, 0.9], [-0.7, 0.4]])
        self.c = np.array([0.5, 0.6, 0.7, 0.8])
        self.offsets = np.array([[0.01, -0.02, 0.0, 0.01], [-0.01, 0.02, 0.01, 0.0], [0.0, 0.0, -0.01, -0.01]])
        self.n_calls = 0

    def _nu(self, u):
        z = self.b @ (np.asarray(u) - U_TRUE)
        return self.c + np.tanh(z), (1.0 - np.tanh(z) ** 2)[:, None] * self.b

    def predict(self, u):
        self.n_calls += self.n_members
        nu, _ = self._nu(u)
        return Evaluation(np.asarray(u), nu[None] + self.offsets)

    def evaluate(self, u):
        self.n_calls += self.n_members
        nu, jac = self._nu(u)
        return Evaluation(np.asarray(u), nu[None] + self.offsets, np.broadcast_to(jac, (self.n_members,) + jac.shape))


def _objective(method, budget=600):
    model = ToyModel()
    ref = ReferenceData(conditions=(400.0, 300.0, 200.0, 100.0), values=model.c.copy(), sigma=np.full(4, 0.01), meta={})
    return model, opt.Objective(model, ref, np.full(4, 0.01), lo=[-2.0, -2.0], hi=[2.0, 2.0], budget_runs=budget,
                                method=method)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "bayesian optimisation" else n
                                  for n in opt.METHODS])  # the Gaussian process costs 25 s
def test_each_method_finds_the_optimum_of_a_smooth_loss(name):
    budget = 3 * (40 if name == "bayesian optimisation" else 120)  # evaluations of 3 runs (the GP costs ~0.3 s each)
    model, obj = _objective(name, budget=budget)
    trace = opt.METHODS[name](obj, np.array([1.2, 0.6]), seed=0)
    u, loss = trace.best()
    # Adam's decaying step (x0.9 per iteration, the job's) stops it short; the GP smooths at its noise level
    tol = {"adam (tangent)": 0.1, "bayesian optimisation": 0.05}.get(name, 0.01)
    assert np.max(np.abs(u - U_TRUE)) < tol, (name, u, trace.stop_reason)
    # a forward evaluation costs M runs, a tangent one M (1 + P); the runs stay within the budget
    per = model.n_members * (3 if name.endswith("(tangent)") else 1)
    assert np.all(np.diff(trace.runs) == per) and trace.runs[0] == per
    assert trace.runs[-1] == per * model.n_calls // model.n_members <= budget
    assert np.all(np.diff(trace.wall) >= 0)


def test_a_method_stops_at_the_budget_and_keeps_its_best():
    model, obj = _objective("cma-es", budget=30)  # ten evaluations
    trace = opt.cma_es(obj, np.array([1.2, 0.6]), seed=1)
    assert trace.stop_reason == "budget spent"
    assert len(trace.loss) == 10 and model.n_calls == 30
    best = trace.best_so_far()
    assert np.all(np.diff(np.asarray(trace.loss)[best]) <= 0)
    assert trace.loss[best[-1]] == min(trace.loss)


def test_gauss_newton_on_exact_jacobians_converges_quadratically():
    _, obj = _objective("gn", budget=300)
    trace = opt.gauss_newton(obj, np.array([0.9, 0.1]), jacobian="tangent")
    assert trace.stop_reason.startswith("converged")
    assert len(trace.loss) < 12 and trace.best()[1] < 1.0  # the member offsets' floor is ~1.1/2


def test_mahalanobis_distance_and_door_checks():
    cov = np.array([[4.0, 0.0], [0.0, 0.25]])
    assert opt.mahalanobis2([2.0, 0.5], [0.0, 0.0], cov) == pytest.approx(2.0)
    model = ToyModel()
    ref = ReferenceData(conditions=(400.0, 300.0, 200.0, 100.0), values=model.c, sigma=np.full(4, 0.01), meta={})
    with pytest.raises(ValueError, match="lo < hi"):
        opt.Objective(model, ref, np.ones(4), lo=[0.0, 1.0], hi=[1.0, 1.0], budget_runs=30, method="x")
    with pytest.raises(ValueError, match="less than one evaluation"):
        opt.Objective(model, ref, np.ones(4), lo=[0.0, 0.0], hi=[1.0, 1.0], budget_runs=2, method="x")
    _, obj = _objective("gn")
    with pytest.raises(ValueError, match="jacobian="):
        opt.gauss_newton(obj, np.zeros(2), jacobian="adjoint")


def test_cma_es_runs_in_one_dimension_up_to_the_box():
    """A 1-D loss that falls towards the box's edge drives the step size up (where ``cma``'s
    own bound handling breaks); the estimate ends at the edge."""
    model = ToyModel()
    model.b = np.abs(model.b[:, :1])
    ref = ReferenceData(conditions=(400.0, 300.0, 200.0, 100.0), values=model.c + 1.5, sigma=np.full(4, 0.01), meta={})
    u_true = U_TRUE[:1]
    model._nu = lambda u: (model.c + np.tanh(model.b @ (np.asarray(u) - u_true)), None)
    obj = opt.Objective(model, ref, np.full(4, 0.01), lo=[-2.0], hi=[2.0], budget_runs=3 * 40, method="cma-es")
    trace = opt.cma_es(obj, np.array([0.5]), seed=1)
    assert np.all(np.abs(np.asarray(trace.u)) <= 2.0)
    assert trace.best()[0][0] == pytest.approx(2.0)
