"""The shaken box of the seed's vibration segregation (section 7): the hexagonal bed, the
records at one phase of the shaking, the signed separation, and shaking that would throw discs
out of the box refused at the door."""

import dataclasses

import jax
import numpy as np
import pytest

from dem_jax import generate
from dem_jax.particles import make_discs
from dem_jax.scenarios import vibration_segregation as V
from dem_jax.simulate import init_state


def test_shaking_that_throws_discs_out_of_the_box_is_refused_naming_the_settings():
    box = V.ShakenBox.size_case()
    with pytest.raises(ValueError, match="amplitude=0.05 m, frequency=8.0 Hz"):
        V.ShakenBox.size_case(amplitude=0.05, frequency=8.0, height=box.box_height)
    with pytest.raises(ValueError, match="kind"):
        V.ShakenBox(kind="shape")
    with pytest.raises(ValueError, match="steps_per_collision"):
        V.ShakenBox(steps_per_collision=10)
    # a sweep setting beyond the box's headroom is refused before any bed is built or run
    with pytest.raises(ValueError, match="amplitude=0.04 m, frequency=10.0 Hz"):
        V.simulate(box, [None], settings=[(0.02, 5.0), (0.04, 10.0)])


def test_the_large_discs_start_in_touching_hexagonal_rows_between_the_walls():
    box = V.ShakenBox.size_case()
    pts = V._hexagonal_bed(box)
    r = 0.5 * box.d_a
    assert len(pts) == box.counts[0] == sum(box.per_row - (k % 2) for k in range(box.rows_a))
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts))
    nearest = dist.min(axis=1)
    assert nearest.min() >= box.d_a and nearest.max() < 1.01 * box.d_a  # touching, never overlapping
    assert pts[:, 0].min() >= r and pts[:, 0].max() <= box.width - r and pts[:, 1].min() == pytest.approx(r)
    # records fall at one phase of the box: a whole cycle is a whole number of rebuild blocks
    for b in (box, V.ShakenBox.density_case(), dataclasses.replace(box, frequency=7.3)):
        assert b.record_every % b.rebuild_every == 0
        assert b.record_every * b.dt * b.frequency == pytest.approx(1.0, rel=1e-12)


def test_the_separation_is_negative_with_the_large_below_and_positive_above():
    box = V.ShakenBox.size_case(width=0.33, rows_a=2, depth_b=0.04)
    big = V._hexagonal_bed(box)
    top = big[:, 1].max() + 0.5 * box.d_a
    small = generate.lattice_discs(jax.random.key(0), 40, (0.0, top), box.width, box.d_b, box.d_b).pos
    pos = np.concatenate([big, np.asarray(small)])
    radius = np.r_[np.full(len(big), 0.5 * box.d_a), np.full(len(small), 0.5 * box.d_b)]
    bed = make_discs(pos, radius, material=np.r_[np.zeros(len(big), int), np.ones(len(small), int)])
    walls, bodies = V.shaken_walls(box, dtype=bed.pos.dtype)

    cfg = V.config_for(box, bed)
    obs = V.make_observe(box)
    params = V.box_params(box, dtype=bed.pos.dtype)
    measure = jax.jit(lambda b: obs(init_state(b, walls, params, cfg, bodies), params))
    below = measure(bed)
    above = measure(bed.replace(pos=bed.pos.at[:, 1].set(pos[:, 1].max() + 0.5 * box.d_b - bed.pos[:, 1])))
    assert float(below["separation"]) < -0.3 and float(above["separation"]) == pytest.approx(-float(below["separation"]),
                                                                                            rel=0.05)
    # the index cannot tell the two apart: both are segregated by size (how far depends on how
    # the layers fall across the bins)
    assert float(below["index"]) > 0.5 and float(above["index"]) > 0.5


@pytest.mark.slow  # three programs compiled: about 35 s from an empty compilation cache
def test_the_rate_outcome_equals_the_sweeps_rate_and_its_tangents_equal_central_differences():
    """Two discs, heavy and light, resting on the floor of a box shaken below 1 g: the rate
    outcome's value equals the rate of :func:`simulate`'s records, and its forward tangents
    with respect to the amplitude and the frequency (traced body parameters) equal central
    differences (float64)."""
    box = V.ShakenBox.density_case(width=0.15, bed_depth=0.03, duration=0.15, amplitude=0.0005, frequency=20.0, height=0.2)
    r = 0.5 * box.d_a
    rho = np.array([box.rho_a, box.rho_b])
    sag = rho * np.pi * r * r * V.G / box.kn  # each disc's resting overlap with the floor
    bed = make_discs(np.array([[0.05, r - sag[0]], [0.10, r - sag[1]]]), np.full(2, r), density=rho,
                     material=np.array([0, 1]))
    with pytest.raises(ValueError, match="amplitude=0.1005 m"):  # the estimator's reach is checked at the door
        V.rate_outcome(box, [bed], reach=(0.1, 0.0))
    with pytest.raises(ValueError, match="fewer than 3 records"):
        V.rate_outcome(box, [bed], start=0.1)
    outcome, members = V.rate_outcome(box, [bed])
    member = jax.tree_util.tree_map(lambda a: a[0], members)
    run = jax.jit(lambda A, f, dA, df: jax.jvp(lambda A, f: outcome({"amplitude": A, "frequency": f}, member)[0][0],
                                                 (A, f), (dA, df)))  # (rate, its tangent along (dA, df))
    swept = V.simulate(box, [bed])
    A, f = box.amplitude, box.frequency
    rate, _ = run(A, f, 0.0, 0.0)
    assert float(rate) == pytest.approx(V.separation_rate(swept["t"], swept["separation"][0, 0]), rel=1e-9)
    h = 1e-4
    for dA, df in ((h * A, 0.0), (0.0, h * f)):
        central = (run(A + dA, f + df, 0.0, 0.0)[0] - run(A - dA, f - df, 0.0, 0.0)[0]) / 2
        assert float(run(A, f, dA, df)[1]) == pytest.approx(float(central), rel=1e-6)
        assert abs(float(central)) > 0
