"""The slot hopper (seed, section 11): mass balance through the sample lines, every particle
accounted for, the seed's equal rates and rising speeds, Beverloo's fit, bad input."""

import math

import jax
import numpy as np
import pytest

from dem_jax.scenarios import hopper as H


def test_a_sample_line_outside_the_domain_is_refused_naming_the_setting():
    with pytest.raises(ValueError, match="sample_heights"):
        H.SlotHopper.small(sample_heights=(0.05, -0.5))
    with pytest.raises(ValueError, match="sample_heights"):
        H.SlotHopper.small(sample_heights=(5.0,))
    with pytest.raises(ValueError, match="outlet"):
        H.SlotHopper.small(outlet=0.02)  # under two top sizes: it jams at once
    with pytest.raises(ValueError, match="outlet"):
        H.SlotHopper.small(outlet=0.3)  # wider than the hopper
    with pytest.raises(ValueError, match="half_angle"):
        H.SlotHopper(half_angle=85.0)


def test_the_fill_is_sized_to_the_bed_asked_for():
    h = H.SlotHopper.small()
    # the loose fill holds the discs at its solid fraction, the walls stand above it
    assert h.area_below(h.loose_top) * h.loose_fraction == pytest.approx(h.n_discs * h.mean_area, rel=1e-9)
    assert h.wall_top > h.loose_top
    assert h.area_below(h.transition) == pytest.approx(0.5 * (h.width + h.outlet) * h.transition)


def test_beverloo_fit_recovers_the_law_it_was_made_from():
    d, rho, C, k = 0.025, 2000.0, 1.2, 1.6
    D = np.array([0.1, 0.14, 0.2, 0.26, 0.32])
    rng = np.random.default_rng(1)
    W = C * rho * math.sqrt(H.G) * (D - k * d) ** 1.5 * (1 + 0.005 * rng.standard_normal(D.size))
    fit = H.beverloo_fit(D, W, d, rho)
    assert fit["C"] == pytest.approx(C, rel=0.03)
    assert fit["k"] == pytest.approx(k, abs=0.1)
    assert np.abs(fit["residuals"]).max() < 0.02 * W.max()
    with pytest.raises(ValueError, match="at least 3"):
        H.beverloo_fit(D[:2], W[:2], d, rho)


def test_steady_rate_is_the_slope_after_the_start_until_most_has_left():
    t = np.linspace(0.0, 4.0, 401)
    discharged = np.minimum(t, 0.1) * 50.0 + np.maximum(t - 0.1, 0.0) * 300.0  # a start-up, then 300 kg/s per m
    discharged = np.minimum(discharged, 1000.0)  # an empty hopper: nothing more leaves
    assert H.steady_rate(t, discharged, total=1000.0) == pytest.approx(300.0, rel=1e-9)
    with pytest.raises(ValueError, match="run longer"):
        H.steady_rate(t[:20], discharged[:20], total=1000.0)


@pytest.fixture(scope="module")
def drained():
    h = H.SlotHopper.small(duration=0.8)
    bed = H.fill(h, jax.random.key(3))
    out = H.simulate(h, bed)
    return h, out, H.analyse(h, out, window=0.05)


@pytest.mark.slow
def test_mass_through_each_line_equals_the_mass_lost_above_it(drained):
    h, out, a = drained
    # the hard count (centres that crossed) and the smooth band estimate, integrated over the run
    for line in range(3):  # the lines covered for the whole run
        assert a["lost_above"][line] > 0.3 * out["mass"].sum()
        assert a["crossed"][line] == pytest.approx(a["lost_above"][line], rel=0.01)
        assert a["band_mass"][line] == pytest.approx(a["lost_above"][line], rel=0.05)


@pytest.mark.slow
def test_every_particle_is_in_the_hopper_below_it_or_gone(drained):
    h, out, a = drained
    last, mass = out["records"]["pos"][-1], out["mass"]
    gone = last[:, 1] < -h.drop  # parked below the domain by the open bottom
    falling = ~gone & (last[:, 1] <= 0)
    assert a["discharged"][-1] == pytest.approx(mass[gone].sum() + mass[falling].sum(), rel=1e-6)
    assert gone.sum() > 0.3 * len(mass)


@pytest.mark.slow
def test_covered_lines_carry_the_same_rate_and_the_flow_speeds_up_towards_the_slot(drained):
    h, out, a = drained
    steady = (a["t"] > 0.2) & (a["t"] < 0.7)  # after the start, while the transition stays covered
    rate = a["crossing_rate"][steady].mean(axis=0)
    assert rate[1] == pytest.approx(rate[0], rel=0.05) and rate[2] == pytest.approx(rate[0], rel=0.05)
    speed = a["band_speed"][steady].mean(axis=0)
    assert speed[0] > 1.5 * speed[1] > 1.5 * speed[2] > 0  # the seed: 3, 0.7, 0.4 m/s
