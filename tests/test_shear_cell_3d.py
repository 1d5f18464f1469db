"""The 3-D wall-friction shear cell: force balances of a sheared sample, the Coulomb bound at
the plate, nu rising with mu, and the door checks."""

import dataclasses

import jax
import numpy as np
import pytest

from dem_jax.scenarios import shear_tester as st
from dem_jax.scenarios.shear_cell_3d import ShearCell3D, read_cell
from dem_jax.simulate import rollout

TINY = ShearCell3D(n_particles=80, width=6e-3, loads=(1.0,), stage_shear=0.3e-3, preshear=0.3e-3, prep_time=0.03)


@pytest.fixture(scope="module")
def sheared():
    """The tiny cell prepared once and sheared at mu = 0.3 (float64), recording every plane's
    load besides the tester's observables."""
    state, config = st.prepare(TINY, jax.random.key(0))
    params = st.tester_params(TINY, mu=0.3)

    def observe(s, p):
        return {**st.shear_observe(s, p), "planes": s.wall_force}

    final, rec = jax.jit(lambda s, p: rollout(s, p, config, TINY.n_steps, observe=observe,
                                              record_every=TINY.record_every))(state, params)
    return state, config, final, {k: np.asarray(v) for k, v in rec.items()}


@pytest.mark.slow  # the cell's preparation compiles several programs; the long suite runs it
def test_sheared_sample_balances_its_forces(sheared):
    """Over the settled window the planes hold the sample: the forces it exerts on them sum to
    its weight (x, y: zero; z: -W), so the plate's x-force is the shear force; at every record
    the plate's friction is within Coulomb's bound mu_wall * its normal force; the chamber
    travels the shear distance."""
    state, config, final, rec = sheared
    assert int(final.diag.flags) == 0
    w = np.asarray(st.stage_weights(TINY))[0]

    def mean(x):
        return np.tensordot(w, x, axes=(0, 0))

    weight = float(np.sum(state.particles.mass)) * 9.81
    total = mean(rec["planes"].sum(axis=1))  # (3,) [N]
    np.testing.assert_allclose(total, [0.0, 0.0, -weight], atol=0.01 * TINY.loads[0])
    shear, plate = float(mean(rec["shear"])), mean(rec["plate"])
    assert shear > 0.05 * TINY.loads[0]  # the sample is sheared
    assert plate[0] == pytest.approx(shear, rel=0.03)
    assert np.all(np.abs(rec["plate"][:, 0]) <= 0.3 * np.abs(rec["plate"][:, 2]) + 1e-12)
    assert -plate[2] > 0.5 * TINY.loads[0]  # the plate carries most of the load (the chamber walls the rest)
    np.testing.assert_allclose(rec["planes"][:, 5, 2], rec["normal"], rtol=1e-12)  # the lid body is its plane
    travel = TINY.shear_speed * TINY.dt * TINY.n_steps
    assert float(final.walls.point[1, 0] - state.walls.point[1, 0]) == pytest.approx(travel, rel=1e-9)


def test_cell_settings_and_door_checks(tmp_path):
    with pytest.raises(ValueError, match="load 400 N is outside"):
        dataclasses.replace(TINY, loads=(400.0,))
    with pytest.raises(ValueError, match="invalid mu_r"):
        dataclasses.replace(TINY, mu_r=-0.1)
    with pytest.raises(ValueError, match="invalid width"):
        dataclasses.replace(TINY, width=1e-3)
    from dem_jax.scenarios.shear_cell_3d import cell_text

    path = tmp_path / "cell.toml"
    path.write_text(cell_text(TINY))
    assert read_cell(path) == TINY


@pytest.mark.slow
def test_nu_rises_with_mu():
    """One prepared sample sheared at mu = 0.1, 0.3, 0.6: nu per load state rises with mu, and
    the plate's own ratio (its shear over its normal load) keeps the Coulomb bound mu."""
    cell = ShearCell3D(n_particles=150, width=7e-3, loads=(2.0, 1.0), stage_shear=0.3e-3, preshear=0.5e-3)
    state, config = st.prepare(cell, jax.random.key(1))
    run = jax.jit(lambda s, p: st.shear_run(cell, s, p, config))
    nus = []
    for mu in (0.1, 0.3, 0.6):
        final, rec = run(state, st.tester_params(cell, mu=mu))
        assert int(final.diag.flags) == 0
        nus.append(np.asarray(st.effective_friction(cell, rec["shear"], rec["normal"])))
        plate = np.asarray(rec["plate"])  # pressed down (-z), dragged along the plane
        assert np.all(np.hypot(plate[:, 0], plate[:, 1]) <= -mu * plate[:, 2] * (1 + 1e-9)), mu
    nus = np.array(nus)
    assert np.all(np.diff(nus, axis=0) > 0.02), nus


@pytest.mark.slow
def test_rolling_resistance_raises_nu_and_zero_is_the_linear_model():
    """The cell with rolling friction (linear-rolling in 3-D): one sample prepared at mu_r = 0
    and sheared at mu = 0.3 gives the linear model's nu at mu_r = 0 (to round-off) and a higher
    nu at every load at mu_r = 0.2."""
    cell = ShearCell3D(n_particles=150, width=7e-3, loads=(2.0, 1.0), stage_shear=0.3e-3, preshear=0.5e-3, mu_r=0.0)
    state, config = st.prepare(cell, jax.random.key(1))
    linear = dataclasses.replace(cell, mu_r=None)
    c = state.contacts
    lin_state = state.replace(contacts=c.replace(nbr_xi=c.nbr_xi[..., :3], pair_xi=c.pair_xi[..., :3],
                                                 wall_xi=c.wall_xi[..., :3]))
    _, rec = jax.jit(lambda s, p: st.shear_run(linear, s, p, config.replace(contact_model="linear")))(
        lin_state, st.tester_params(linear, mu=0.3))
    nu_linear = np.asarray(st.effective_friction(linear, rec["shear"], rec["normal"]))
    run = jax.jit(lambda s, p: st.shear_run(cell, s, p, config))
    nus = []
    for mu_r in (0.0, 0.2):
        final, rec = run(state, st.tester_params(cell, mu=0.3, mu_r=mu_r))
        assert int(final.diag.flags) == 0
        nus.append(np.asarray(st.effective_friction(cell, rec["shear"], rec["normal"])))
    nus = np.array(nus)
    np.testing.assert_allclose(nus[0], nu_linear, rtol=1e-9)
    assert np.all(nus[1] > nus[0] + 0.02), nus
