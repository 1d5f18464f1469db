"""The tumbler's measures (issue 7, must-show 4): the decaying-sinusoid fit of a centroid
signal and the mixing index on constructed states."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dem_jax import measure
from dem_jax.measure import fits

GAMMA, PERIOD = 0.7, 0.61  # the seed's tumbler (per revolution)


def signal(t, noise=0.0, seed=0):
    clean = 0.1 + 0.02 * np.exp(-GAMMA * t) * np.cos(2 * np.pi * t / PERIOD + 0.3)
    return clean + noise * 0.02 * np.random.default_rng(seed).standard_normal(t.shape)


@pytest.mark.parametrize("noise", [0.0, 0.02])
def test_fit_recovers_decay_rate_and_period(noise):
    t = np.linspace(0.0, 4.0, 400)
    fit = fits.fit_decaying_sinusoid(t, signal(t, noise))
    assert float(fit["gamma"]) == pytest.approx(GAMMA, rel=0.01)
    assert float(fit["period"]) == pytest.approx(PERIOD, rel=0.01)
    assert float(fit["rms"]) <= 1.5 * noise * 0.02 + 1e-9


def test_fit_is_differentiable_and_matches_finite_differences():
    """The fixed-step fit is a smooth function of the data: d gamma / d y along a direction v
    by jvp equals the central difference of the fit (same start), float64."""
    t = np.linspace(0.0, 4.0, 300)
    y = jnp.asarray(signal(t, 0.02))
    start = fits.initial_guess(t, np.asarray(y))
    v = jnp.asarray(np.random.default_rng(1).standard_normal(t.shape)) * 1e-3
    gamma = lambda yy: fits.fit_decaying_sinusoid(t, yy, start=start)["gamma"]
    _, tangent = jax.jvp(gamma, (y,), (v,))
    h = 1e-3
    fd = (gamma(y + h * v) - gamma(y - h * v)) / (2 * h)
    assert np.isfinite(float(tangent)) and abs(float(tangent)) > 0
    assert float(tangent) == pytest.approx(float(fd), rel=1e-5)


def test_fit_rejects_bad_series():
    with pytest.raises(ValueError, match="increasing"):
        fits.fit_decaying_sinusoid(np.array([0.0, 1, 1, 2, 3, 4, 5, 6]), np.zeros(8))
    with pytest.raises(ValueError, match="finite"):
        fits.fit_decaying_sinusoid(np.arange(10.0), np.full(10, np.nan))


def lattice(n=16):
    """n x n discs at the centres of a unit-spaced grid over 0..n (bins of 2 hold 2 x 2)."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return np.stack([i.ravel() + 0.5, j.ravel() + 0.5], axis=1), i.ravel(), j.ravel()


def test_mixing_index_segregated_mixed_random_and_smooth():
    pos, i, j = lattice()
    act = np.ones(len(pos), bool)
    index = lambda species, smooth=0.0: float(measure.mixing_index(jnp.asarray(pos), species, act, (0, 0), (16, 16), 2.0, smooth))
    assert index((i >= 8).astype(float)) == pytest.approx(1.0, abs=1e-12)  # two halves
    assert index(((i + j) % 2).astype(float)) == pytest.approx(0.0, abs=1e-12)  # checkerboard: every bin half and half
    rnd = np.random.default_rng(0).permutation(np.repeat([0.0, 1.0], len(pos) // 2))
    assert 0.2 < index(rnd) < 0.8  # a random mixture of 4 per bin: about 1 / sqrt(4)
    # the kernel-smoothed form tends to the binned one and is differentiable in the positions
    assert index(rnd, smooth=0.1) == pytest.approx(index(rnd), rel=1e-4)
    g = jax.grad(lambda p: measure.mixing_index(p, rnd, act, (0, 0), (16, 16), 2.0, smooth=1.0))(jnp.asarray(pos))
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)
    # padding rows do not count
    act2 = act.copy()
    act2[i >= 8] = False
    assert index((i >= 8).astype(float)) == 1.0 and np.isfinite(
        float(measure.mixing_index(jnp.asarray(pos), ((j >= 8)).astype(float), act2, (0, 0), (16, 16), 2.0)))


def test_segregation_index_by_size_and_by_density_mass_weighted():
    pos, i, j = lattice()
    act = np.ones(len(pos), bool)
    rng = np.random.default_rng(2)

    def index(value, weights=None, smooth=0.0):
        return float(measure.segregation_index(jnp.asarray(pos), value, act, (0, 0), (16, 16), 2.0, smooth,
                                               None if weights is None else jnp.asarray(weights)))

    for big, small in ((0.08, 0.02), (3600.0, 1600.0)):  # the seed's sizes [m] and densities [kg/m^3]
        layered = np.where(j >= 8, big, small)  # the large (or heavy) ones on top
        mass = np.where(j >= 8, 5.0, 1.0)
        assert index(layered) == pytest.approx(1.0, abs=1e-12)
        assert index(layered, weights=mass) == pytest.approx(1.0, abs=1e-12)
        assert index(np.where((i + j) % 2, big, small)) == pytest.approx(0.0, abs=1e-12)
        mixed = rng.permutation(layered)
        assert 0.2 < index(mixed) < 0.8  # 4 per bin: about 1 / sqrt(4)
        assert index(mixed, smooth=0.1) == pytest.approx(index(mixed), rel=1e-4)
    # a size distribution sorted into bins of one size each is fully segregated; shuffled it is not
    sizes = rng.uniform(0.02, 0.08, (8, 8))[i // 2, j // 2]
    assert index(sizes) == pytest.approx(1.0, abs=1e-9)
    assert index(rng.permutation(sizes)) < 0.8
