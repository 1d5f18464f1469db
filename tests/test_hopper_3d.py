"""The open bottom in 3-D (SimConfig.outflow_z) and the slot hopper of spheres: spheres leave
when their centres fall through it, at the free-fall times; a bed on the closed gate loads the
walls with its weight; the discharge is steady (Beverloo: the rate does not depend on the
head); wrong settings are refused at the door."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.scenarios import hopper_3d as h3
from dem_jax.walls.planes import extruded_triangles

G = 9.81


def count_active(state, params):
    return jnp.sum(state.particles.active)


def test_spheres_leave_through_the_open_bottom_at_their_free_fall_times():
    """Spheres spaced apart fall from rest in a box without a floor; each leaves the run (turns
    inactive, no ESCAPED) at the step its centre passes outflow_z, so the count still in the
    run follows z0 - g t^2 / 2 >= outflow_z."""
    rng = np.random.default_rng(3)
    z0 = np.linspace(0.01, 0.05, 9)
    pos = np.stack([rng.uniform(0.004, 0.016, 9), rng.uniform(0.004, 0.016, 9), z0], axis=1)
    spheres = dj.make_spheres(pos, 1e-3)
    sides = dj.make_planes([[0, 0, 0], [0.02, 0, 0], [0, 0, 0], [0, 0.02, 0]],
                           [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
    params = dj.make_params(kn=1e3, mu=0.5, eps=0.5, gravity=(0.0, 0.0, -G))
    dt = 1e-5
    cfg = dj.make_config(spheres, dt, (-1e-3, -1e-3, -0.02), (0.021, 0.021, 0.06), walls=sides, outflow_z=-0.01)
    res = dj.run(spheres, params, cfg, 12000, walls=sides, observe=count_active, record_every=200)
    expected = (z0[None] - 0.5 * G * res.times[:, None] ** 2 >= -0.01).sum(axis=1)  # Verlet is exact under gravity
    np.testing.assert_array_equal(res.records, expected)
    assert expected[0] == 9 and len(set(expected.tolist())) > 5  # they leave one by one
    assert int(res.records[-1]) == 0 and int(res.state.diag.flags) == 0
    assert np.all(np.asarray(res.state.particles.pos)[:, 2] < cfg.domain_lo[2])  # parked below the domain


def test_open_bottom_and_hopper_settings_are_refused_at_the_door():
    spheres = dj.make_spheres([[0.0, 0.0, 0.01]], 1e-3)
    params = dj.make_params(kn=1e3, gravity=(0.0, 0.0, -G))
    base = dict(dt=1e-5, domain_lo=(-0.01, -0.01, -0.01), domain_hi=(0.01, 0.01, 0.03))
    for kw, match in [(dict(outflow_z=-0.02), "outflow_z=-0.02 must lie inside"),
                      (dict(outflow_z=-0.005, periodic_z=True), "periodic_z closes"),
                      (dict(outflow_y=0.0), "in 3-D use outflow_z")]:
        cfg = dj.make_config(spheres, **base, **kw)
        with pytest.raises(ValueError, match=match):
            dj.run(spheres, params, cfg, 10)
    discs = dj.make_discs([[0.0, 0.0]], 1e-3)
    cfg = dj.make_config(discs, 1e-5, (-0.01, -0.01), (0.01, 0.01), outflow_z=0.0)
    with pytest.raises(ValueError, match="in 2-D use outflow_y"):
        dj.run(discs, dj.make_params(kn=1e3), cfg, 10)
    small = h3.SlotHopper3D.small()
    for kw, match in [(dict(outlet=0.009), "jams at once"), (dict(outlet=0.06), "narrower than width"),
                      (dict(depth=0.01), "below 3 cells"), (dict(drop=0.005), "at least two top sizes"),
                      (dict(half_angle=85.0), "half_angle"), (dict(eps=0.0), "eps")]:
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(small, **kw)
    with pytest.raises(ValueError, match="polyline must be"):
        extruded_triangles([(0.0, 0.0)], 0.0, 1.0)
    with pytest.raises(ValueError, match="y_lo < y_hi"):
        extruded_triangles([(0.0, 0.0), (1.0, 0.0)], 1.0, 0.0)


def test_the_fill_lattice_stays_inside_the_hopper():
    for hopper in (h3.SlotHopper3D.small(), h3.SlotHopper3D(), h3.SlotHopper3D(half_angle=0.0)):
        sites, p = h3.lattice_sites(hopper), hopper.pitch
        assert len(sites) >= hopper.n_spheres
        half = np.array([hopper.width_at(z - 0.5 * p) for z in sites[:, 2]]) / 2
        assert np.all(np.abs(sites[:, 0]) + 0.5 * p <= half + 1e-12) and np.all(sites[:, 2] - 0.5 * p > 0)
        assert np.all((sites[:, 1] > 0) & (sites[:, 1] + 0.5 * p <= hopper.depth + 1e-12))
        gap = np.linalg.norm(sites[:, None] - sites[None], axis=2) + np.eye(len(sites))
        assert gap.min() >= p * (1 - 1e-12)


@pytest.mark.slow
def test_a_settled_bed_loads_the_walls_with_its_weight_and_drains_steadily():
    """The small hopper: its bed at rest on the gate presses on the walls with its weight (2 %);
    drained, the mass that left plus the mass still in the run is the bed's, and the rate over
    the first and the second half of the steady window agree within 10 % (Beverloo's rate does
    not depend on the head)."""
    jax.config.update("jax_enable_x64", True)
    hopper = h3.SlotHopper3D.small()
    bed = h3.fill(hopper, jax.random.key(0))
    walls = h3.hopper_walls(hopper, gate=True)
    params = h3.hopper_params(hopper)
    lo, hi = hopper.domain()
    cfg = dj.make_config(bed, hopper.dt, lo, hi, walls=walls, skin=hopper.skin, max_neighbors=14, periodic_y=True)
    rest = dj.run(bed, params, cfg, 2000, walls=walls, grow=True).state
    weight = float(np.sum(np.asarray(bed.mass))) * G
    np.testing.assert_allclose(-float(np.sum(np.asarray(rest.wall_force)[:, 2])), weight, rtol=0.02)
    out = h3.discharge(hopper, bed)
    mass = np.asarray(bed.mass)
    left = np.asarray(out["records"]["left"])
    assert left[-1] == pytest.approx(mass[~np.asarray(out["state"].particles.active)].sum(), rel=1e-12)
    t, q = out["t"], out["discharged"]
    sel = (t >= 0.1) & (q <= h3.STEADY_UPTO * out["total"])
    assert sel.sum() > 20 and 0 < out["rate"]
    half = np.flatnonzero(sel)[sel.sum() // 2]
    first = np.polyfit(t[sel & (np.arange(len(t)) < half)], q[sel & (np.arange(len(t)) < half)], 1)[0]
    second = np.polyfit(t[sel & (np.arange(len(t)) >= half)], q[sel & (np.arange(len(t)) >= half)], 1)[0]
    np.testing.assert_allclose(second, first, rtol=0.1)
