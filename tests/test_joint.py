"""Joint calibration (issue 7): the Levenberg-Marquardt loop over several experiments
recovers known parameters of an analytic model and gives its analytic covariance and
per-experiment information; bad targets are named; the vibrated bed's outcomes (the eps
experiment) rises with eps beyond its ensemble scatter."""

import math

import jax
import numpy as np
import pytest

from calibration.joint import JointSettings, Target, fit_joint
from calibration.model import Evaluation
from calibration.transforms import ParameterSpace
from calibration.vibrated_bed import VibratedBedModel
from dem_jax.scenarios import vibrated_bed as vb

SPACE = ParameterSpace.of(["mu", "eps"])


class Analytic:
    """y(mu, eps) per member: a fixed member offset (matched members) plus ``f``."""

    def __init__(self, f, members=3):
        self.f, self.offsets = f, np.linspace(-0.01, 0.01, members)[:, None]

    def predict(self, u):
        v = SPACE.to_physical(np.asarray(u, float))
        y = np.asarray(self.f(float(v["mu"]), float(v["eps"])), float)
        return Evaluation(np.asarray(u, float), y[None, :] + self.offsets)


def friction_like(mu, eps):
    return [0.8 * mu - 0.2 * mu**2 + 0.01 * eps, 0.5 * mu]


def bounce_like(mu, eps):
    return [4.0 + 6.0 * eps**2 + 0.1 * mu]


def test_joint_fit_recovers_known_parameters_and_the_analytic_covariance():
    truth = {"mu": 0.5, "eps": 0.7}
    a, b = Analytic(friction_like), Analytic(bounce_like)
    ref_a, ref_b = np.mean(a.predict(SPACE.to_unconstrained(truth)).outcomes, 0), np.mean(b.predict(SPACE.to_unconstrained(truth)).outcomes, 0)
    sig_a, sig_b = np.array([0.01, 0.02]), np.array([0.05])
    targets = [Target("shear", a, ref_a, sig_a), Target("bed", b, ref_b, sig_b, weight=2.0)]
    fit = fit_joint(targets, SPACE, {"mu": 0.8, "eps": 0.45}, JointSettings(max_iterations=20, fd_step=1e-4, tol_u=1e-7))
    assert fit.values["mu"] == pytest.approx(0.5, abs=1e-5) and fit.values["eps"] == pytest.approx(0.7, abs=1e-5)
    # analytic Jacobian in physical units at the truth, with the scales of the start
    sem = np.std(np.linspace(-0.01, 0.01, 3), ddof=1) / math.sqrt(3)
    sa, sb = np.sqrt(sig_a**2 + sem**2), np.sqrt(sig_b**2 + sem**2)
    mu, eps = 0.5, 0.7
    ja = np.array([[0.8 - 0.4 * mu, 0.01], [0.5, 0.0]]) / sa[:, None]
    jb = math.sqrt(2.0) * np.array([[0.1, 12.0 * eps]]) / sb[:, None]
    cov = np.linalg.inv(ja.T @ ja + jb.T @ jb)
    np.testing.assert_allclose(fit.covariance, cov, rtol=1e-3)
    np.testing.assert_allclose(fit.information["shear"], ja.T @ ja, rtol=1e-3, atol=1e-6)
    assert fit.information["bed"][1, 1] > 100 * fit.information["shear"][1, 1]  # the bed pins eps
    assert fit.history[-1]["loss"] < 1e-8 < fit.history[0]["loss"]


def test_bad_targets_are_named():
    with pytest.raises(ValueError, match="sigma must be >= 0"):
        Target("x", None, [1.0], [-1.0])
    with pytest.raises(ValueError, match="weight"):
        Target("x", None, [1.0], [0.1], weight=0.0)
    with pytest.raises(ValueError, match="finite"):
        Target("x", None, [np.nan], [0.1])
    wrong = Target("shear", Analytic(friction_like), [0.3, 0.2, 0.1], 0.01)  # 3 values, the model gives 2
    with pytest.raises(ValueError, match="'shear': the model gives"):
        fit_joint([wrong], SPACE, {"mu": 0.5, "eps": 0.5})


@pytest.mark.slow
def test_vibrated_bed_outcomes_rise_with_restitution():
    bed = vb.VibratedBed(spin_up_cycles=4, measure_cycles=8)
    model = VibratedBedModel(bed, [jax.random.PRNGKey(k) for k in range(3)], SPACE)
    lo = model.predict(SPACE.to_unconstrained({"mu": 0.5, "eps": 0.4}))
    hi = model.predict(SPACE.to_unconstrained({"mu": 0.5, "eps": 0.8}))
    assert lo.outcomes.shape == (3, 2)
    diff = hi.outcomes - lo.outcomes  # matched members
    assert np.all(diff > 0)  # both h/d and <v^2>, every member
    assert np.all(diff.mean(0) > 4 * diff.std(0, ddof=1) / math.sqrt(3))
    assert np.all(lo.outcomes[:, 0] > 1.0)  # the layer stands above the base (h/d)


def test_history_file_holds_every_iteration(tmp_path):
    import h5py

    from calibration.joint import write_history

    truth = {"mu": 0.5, "eps": 0.7}
    a = Analytic(friction_like)
    ref = np.mean(a.predict(SPACE.to_unconstrained(truth)).outcomes, 0)
    b = Analytic(bounce_like)
    ref_b = np.mean(b.predict(SPACE.to_unconstrained(truth)).outcomes, 0)
    targets = [Target("shear", a, ref, 0.01), Target("bed", b, ref_b, 0.05)]
    fit = fit_joint(targets, SPACE, {"mu": 0.3, "eps": 0.5}, JointSettings(max_iterations=3))
    write_history(tmp_path / "h.h5", fit, targets, {"note": "test"})
    with h5py.File(tmp_path / "h.h5", "r") as f:
        assert f["iterations/values"].shape == (len(fit.history), 2)
        np.testing.assert_allclose(f["iterations/values"][-1], [fit.values["mu"], fit.values["eps"]])
        assert f["targets/bed/predicted"].shape == (len(fit.history), 1)
        assert f["targets/shear/predicted"].shape == (len(fit.history), 2)
        assert f.attrs["note"] == "test"
