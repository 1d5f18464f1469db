"""The fitting loop on a model with a known answer (no simulation): Adam reaches the
least-squares optimum, the stopping rule fires, the covariance and the finite-difference
Jacobian are the analytic ones."""

import numpy as np
import pytest

from calibration import fit as fitting
from calibration.model import Evaluation
from calibration.reference import ReferenceData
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


class CurvedModel(LinearModel):
    """nu_k(mu) = a_k + b_k mu^2: Gauss-Newton on secants needs several steps."""

    def _nu(self, u):
        mu = float(self.space.to_physical(np.asarray(u))["mu"])
        return self.a + self.b * mu**2 + self.offsets[:, None], mu


def test_gauss_newton_on_secants_reaches_the_optimum_of_a_curved_model():
    model = CurvedModel(A, B, OFFSETS)
    ref = ReferenceData((300.0, 200.0, 100.0), A + B * 0.7**2, np.full(3, 0.01), {})
    rec = fitting.fit_secant(model, ref, {"mu": 0.2}, np.full(3, 0.01), fitting.FitSettings(max_iterations=20, tol_u=1e-4),
                             step=3e-4)  # a narrow secant: the loop's tolerance is a third of it
    mu = float(model.space.to_physical(rec.u[rec.best])["mu"])
    assert mu == pytest.approx(0.7, abs=1e-3)
    assert rec.stop_reason.startswith("converged") and len(rec.loss) < 12
    assert np.all(np.abs(np.diff(rec.u, axis=0)) <= 0.6 + 1e-12)  # within the trust radius
    assert model.n_calls == len(rec.loss) * 3 * model.n_members  # centre and secant per iteration


def test_gauss_newton_on_secants_halves_its_radius_after_a_rise():
    """A loss that rises past the optimum of a steep model: the step is retaken from the best point."""
    model = CurvedModel(A, 10 * B, OFFSETS)
    ref = ReferenceData((300.0, 200.0, 100.0), A + 10 * B * 0.5**2, np.full(3, 0.01), {})
    rec = fitting.fit_secant(model, ref, {"mu": 2.0}, np.full(3, 0.01), fitting.FitSettings(max_iterations=30, tol_u=1e-4),
                             step=3e-4)
    assert float(model.space.to_physical(rec.u[rec.best])["mu"]) == pytest.approx(0.5, abs=1e-3)
    raised = [k for k in range(1, len(rec.loss)) if rec.loss[k] >= min(rec.loss[:k])]
    for k in raised:
        assert rec.lr[k] == pytest.approx(0.5 * rec.lr[k - 1])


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


def test_sandwich_covariance_is_the_gauss_newton_one_for_independent_errors():
    scale = np.array([0.01, 0.02, 0.04])
    jac = np.stack([B, A], axis=1)
    np.testing.assert_allclose(fitting.sandwich_covariance(jac, scale, np.diag(scale**2)),
                               fitting.covariance(jac, scale), rtol=1e-10)


def test_sandwich_sigma_is_the_spread_of_estimates_with_correlated_load_states():
    """An error that a sample carries through all its load states does not average out over
    them: over many synthetic calibrations of the linear model (the model's ensemble and the
    reference both with correlation 0.8 between load states) the spread of the weighted
    least-squares estimate is the sandwich sigma; the independent-errors sigma is too small."""
    rng = np.random.default_rng(0)
    mu_true, m, rho = 0.7, 8, 0.8
    sd = np.array([0.05, 0.08, 0.1])
    corr = rho + (1 - rho) * np.eye(3)
    sigma_ref = sd / np.sqrt(24)
    estimates, sandwich, independent = [], [], []
    for _ in range(400):
        members = A + B * mu_true + rng.multivariate_normal(np.zeros(3), corr * np.outer(sd, sd), m)
        ref_nu = A + B * mu_true + rng.multivariate_normal(np.zeros(3), corr * np.outer(sigma_ref, sigma_ref))
        scale = np.sqrt(sigma_ref**2 + members.var(0, ddof=1) / m)
        # the model is nu(mu) = members.mean(0) + B (mu - mu_true): one least-squares step
        estimates.append(mu_true + np.linalg.lstsq((B / scale)[:, None], (ref_nu - members.mean(0)) / scale,
                                                   rcond=None)[0][0])
        c = fitting.error_covariance(members, sigma_ref)
        sandwich.append(fitting.sandwich_covariance(B[:, None], scale, c)[0, 0])
        independent.append(fitting.covariance(B[:, None], scale)[0, 0])
    spread = np.std(estimates)
    assert np.sqrt(np.mean(sandwich)) == pytest.approx(spread, rel=0.15)
    assert np.sqrt(np.mean(independent)) < 0.75 * spread


def test_polish_until_inside_walks_a_convex_response_to_its_optimum():
    """nu convex in mu: one secant step from above falls short; the repeated steps arrive."""

    class Convex(LinearModel):
        def _nu(self, u):
            mu = float(self.space.to_physical(np.asarray(u))["mu"])
            return self.a + self.b * mu + 2.0 * (mu - 0.5) ** 2 + self.offsets[:, None], mu

    model = Convex(A, B, OFFSETS)
    space = model.space
    truth = A + B * 0.7 + 2.0 * 0.2**2
    ref = ReferenceData((300.0, 200.0, 100.0), truth, np.full(3, 0.01), {})
    u0 = space.to_unconstrained({"mu": 0.85})
    one = fitting.polish(fitting.secant(model, u0), model.predict(u0).mean, ref, np.full(3, 0.01))
    pol = fitting.polish_until_inside(model, u0, model.predict(u0), ref, max_steps=5)
    err_one = abs(float(space.to_physical(one)["mu"]) - 0.7)
    err = abs(float(space.to_physical(pol.u)["mu"]) - 0.7)
    assert err_one > 0.01 and err < 0.2 * err_one
    assert 2 < len(pol.path) <= 6 and np.allclose(pol.path[0], u0) and np.allclose(pol.path[-1], pol.u)
    assert np.allclose(pol.secant.u, pol.path[-2])  # the Jacobian of the last surface
