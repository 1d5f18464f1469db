"""The tumbler scenario: a coloured bed that starts segregated left/right and mixes as the
drum turns; the record clock is in revolutions."""

import functools

import jax
import numpy as np
import pytest

from dem_jax.scenarios import tumbler as tb

SMALL = tb.Tumbler.scaled(diameter=0.05, d_mean=0.8e-3, revolutions=0.5, settle_steps=60_000)


@functools.lru_cache(maxsize=1)
def half_turn():
    bed, cfg = tb.prepare(SMALL, jax.random.PRNGKey(1))
    return bed, tb.simulate(SMALL, bed, cfg)


@pytest.mark.slow
def test_bed_is_coloured_by_side_and_mixes_as_the_drum_turns():
    bed, out = half_turn()
    x, mat = np.asarray(bed.pos[:, 0]), np.asarray(bed.material)
    assert np.all(mat[x < 0] == 1) and np.all(mat[x >= 0] == 0)
    assert 0.4 < mat.mean() < 0.6
    rec = out["records"]
    assert rec["centroid"][0] < -0.3  # colour 1 starts on the left
    assert rec["mixing"][0] > 0.8  # and segregated
    assert rec["mixing"][-1] < rec["mixing"][0] - 0.1  # half a turn mixes it
    assert abs(rec["centroid"][-1]) < abs(rec["centroid"][0]) - 0.1


@pytest.mark.slow
def test_record_clock_is_in_revolutions():
    _, out = half_turn()
    t = out["t"]
    assert len(t) == SMALL.n_steps // SMALL.record_every == len(out["records"]["centroid"])
    assert t[-1] == pytest.approx(SMALL.revolutions, rel=0.02)
    assert np.all(np.diff(t) > 0)


def test_bad_tumbler_is_refused():
    with pytest.raises(ValueError, match="deep"):
        tb.Tumbler(diameter=0.02)
    with pytest.raises(ValueError, match="fill"):
        tb.Tumbler(fill=0.95)
    with pytest.raises(ValueError, match="sharpness"):
        tb.Tumbler.scaled(sharpness=1.5)
    with pytest.raises(ValueError, match="aspect"):
        tb.Tumbler.scaled(aspect=1.2)


def test_blocky_particles_fill_the_bed_area_of_the_discs():
    """A super-ellipse bed has the discs' solid area: the count follows the shape's area, and
    the lightest body's contact sets the step."""
    discs, cubes = tb.Tumbler.scaled(), tb.Tumbler.scaled(aspect=1.0, sharpness=8.0)
    ratio = cubes.area_ratio
    assert 1.15 < ratio < 4 / np.pi  # a rounded square: between the disc and the square of its major axis
    assert cubes.n_discs == pytest.approx(discs.n_discs / ratio, abs=1)
    assert cubes.dt == pytest.approx(discs.dt * np.sqrt(ratio), rel=1e-9)  # contact time ~ sqrt(mass)
