"""The fitting loop on a model with a known answer (no simulation): Adam reaches the
least-squares optimum, the stopping rule fires, the covariance and the finite-difference
Jacobian are the analytic ones."""

import numpy as np
import pytest

from calibration import fit as fitting
from calibration.reference import ReferenceData
from calibration.shear import Evaluation
from calibration.transforms import ParameterSpace


class LinearModel:
    """nu_k(mu) = a_k + b_k mu per member, plus fixed member offsets (an 'ensemble')."""

    def __init__(self, a, b, offsets):
        self.a, self.b, self.offsets = np.asarray(a), np.asarray(b), np.asarray(offsets)
        self.space = ParameterSpace.of(["mu"])
        self.n_members = len(offsets)
        self.n_calls = 0

    def _nu(self, u):
        mu = float(self.space.to_physical(np.asarray(u))["mu"])
        return self.a + self.b * mu + self.offsets[:, None], mu

    def predict(self, u):
        self.n_calls += self.n_members
        return Evaluation(np.asarray(u, float), self._nu(u)[0])

    def evaluate(self, u):
        nu, mu = self._nu(u)
        dmu_du = self.space.jacobian_diag(np.asarray(u))[0]
        jac = np.broadcast_to((self.b * dmu_du)[None, :, None], nu.shape + (1,))
        self.n_calls += self.n_members
        return Evaluation(np.asarray(u, float), nu, jac.copy())


A, B = np.array([0.1, 0.15, 0.2]), np.array([0.3, 0.4, 0.5])
OFFSETS = np.array([-0.01, 0.0, 0.01])


def reference(mu_true, sigma=0.01):
    return ReferenceData((300.0, 200.0, 100.0), A + B * mu_true, np.full(3, sigma), {})


def test_adam_reaches_the_least_squares_optimum_and_stops():
    model = LinearModel(A, B, OFFSETS)
    ref = reference(0.7)
    scale = np.full(3, 0.01)
    rec = fitting.fit_one(model, ref, {"mu": 0.4}, scale, fitting.FitSettings(max_iterations=500, learning_rate=0.05, decay=1.0, tol_u=1e-3))
    mu = float(model.space.to_physical(rec.u[rec.best])["mu"])
    assert mu == pytest.approx(0.7, abs=0.01)
    assert rec.stop_reason.startswith("converged") and len(rec.loss) < 500
    assert rec.loss[rec.best] < 1e-2 * rec.loss[0]


def test_fd_jacobian_and_covariance_are_the_analytic_ones():
    model = LinearModel(A, B, OFFSETS)
    space = model.space
    u = space.to_unconstrained({"mu": 0.7})
    jac, se = fitting.fd_jacobian(model, u, step=1e-3)
    dmu_du = space.jacobian_diag(u)[0]
    np.testing.assert_allclose(jac[:, 0], B * dmu_du, rtol=1e-4)
    np.testing.assert_allclose(se, 0.0, atol=1e-9)  # linear: every member has the same slope
    scale = np.array([0.01, 0.02, 0.04])
    cov = fitting.covariance(B[:, None], scale)
    assert cov[0, 0] == pytest.approx(1.0 / np.sum((B / scale) ** 2))
    rows = fitting.sensitivity_report(B[:, None], np.full((3, 1), 1e-3), ["mu"], {"mu": 0.7}, scale)
    assert rows[0]["significant"] and rows[0]["identifiable"]
    assert rows[0]["sigma_alone"] == pytest.approx(np.sqrt(cov[0, 0]))
    flat = fitting.sensitivity_report(np.full((3, 1), 1e-4), np.full((3, 1), 1e-3), ["eps"], {"eps": 0.5}, scale)
    assert not flat[0]["significant"] and not flat[0]["identifiable"]


def test_polish_steps_to_the_least_squares_optimum_of_the_response_surface():
    model = LinearModel(A, B, OFFSETS)
    space, ref, scale = model.space, reference(0.7), np.full(3, 0.01)
    u_near = space.to_unconstrained({"mu": 0.76})
    sec = fitting.secant(model, u_near, step=0.15)
    u = fitting.polish(sec, model.predict(u_near).mean, ref, scale)
    # nu is linear in mu, so one step on the secant's surface in u leaves only its curvature error
    assert float(space.to_physical(u)["mu"]) == pytest.approx(0.7, abs=2e-3)
    assert np.all(np.abs(u - u_near) <= 0.15 + 1e-12)
    # far away the step is clipped to the surface's extent, towards the optimum
    u_far = space.to_unconstrained({"mu": 1.5})
    sec = fitting.secant(model, u_far, step=0.15)
    u = fitting.polish(sec, model.predict(u_far).mean, ref, scale)
    np.testing.assert_allclose(u, u_far - 0.15, rtol=0, atol=1e-12)
