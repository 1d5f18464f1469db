"""The sensitivity tool: normalised sensitivities of an outcome with known exponents, and
bands that cover them."""

import numpy as np
import pytest

from calibration.sensitivity import normalised_sensitivities, normalised_sensitivity, plot_sensitivities


def outcome(p, member):
    """y = c_m mu^2 eps^-0.5 (1 + noise_m(mu, eps)): exponents 2 and -0.5 up to member noise."""
    rng = np.random.default_rng(member)
    c, wiggle = rng.uniform(1, 2), rng.normal(0, 0.01, 2)
    return c * p["mu"] ** (2 + wiggle[0]) * p["eps"] ** (-0.5 + wiggle[1]) * np.exp(0.1 * p["speed"])


def test_recovers_exponents_with_covering_bands(tmp_path):
    res = normalised_sensitivity(outcome, {"mu": 0.75, "eps": 0.3, "speed": 0.8}, members=range(8), names=("mu", "eps"))
    mu, eps = res.summaries
    assert mu.lo < 2.0 < mu.hi and abs(mu.mean - 2.0) < 0.02
    assert eps.lo < -0.5 < eps.hi and abs(eps.mean + 0.5) < 0.02
    assert res.members.shape == (8, 2) and "mu" in res.table()
    # a sweep over an operating point, and its figure
    sweep = [normalised_sensitivity(outcome, {"mu": 0.75, "eps": 0.3, "speed": s}, range(4), names=("mu", "eps", "speed"))
             for s in (0.6, 0.8, 1.0)]
    np.testing.assert_allclose([r.summaries[2].mean for r in sweep], [0.06, 0.08, 0.10], rtol=1e-3)  # d ln y / d ln s = 0.1 s
    fig = plot_sensitivities(sweep, "speed")
    fig.savefig(tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 1000


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="at least 2"):
        normalised_sensitivity(outcome, {"mu": 0.5, "eps": 0.3, "speed": 1.0}, members=[0])
    with pytest.raises(ValueError, match="> 0"):
        normalised_sensitivity(outcome, {"mu": 0.0, "eps": 0.3, "speed": 1.0}, members=[0, 1])
    with pytest.raises(ValueError, match="outcome must be > 0"):
        normalised_sensitivity(lambda p, m: -1.0, {"mu": 0.5}, members=[0, 1])


def test_several_outcomes_of_one_run_share_its_calls():
    calls = []

    def two(p, member):
        calls.append(member)
        y = outcome(p, member)
        return {"y": y, "y_squared": y * y}

    res = normalised_sensitivities(two, {"mu": 0.75, "eps": 0.3, "speed": 0.8}, members=range(4), names=("mu", "eps"))
    assert len(calls) == 4 * 2 * 2  # one call per member, parameter and direction
    np.testing.assert_allclose(res["y_squared"].members, 2 * res["y"].members, rtol=1e-12)
    single = normalised_sensitivity(outcome, {"mu": 0.75, "eps": 0.3, "speed": 0.8}, members=range(4), names=("mu", "eps"))
    np.testing.assert_array_equal(single.members, res["y"].members)
