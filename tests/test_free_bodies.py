"""Free rigid bodies and cables: rigid-body motion, momentum exchange with the particles,
a body carried by a bed, cables that hang, go slack and follow a winch."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.walls.bodies import winch_lengths

G = 9.81


def far_disc(x=0.0, y=0.0):
    """One disc (a run needs a particle) resting on a fixed ledge far from everything else:
    (particles, the ledge's walls)."""
    ledge = dj.make_walls([[x - 0.05, y - 0.01]], [[x + 0.05, y - 0.01]])
    return dj.make_discs([[x, y]], radius=0.01, density=1000.0), ledge


def bar(ref, half=0.1, body=0):
    ref = np.asarray(ref, float)
    return dj.make_walls([ref - [half, 0.0]], [ref + [half, 0.0]], body=body)


def test_particles_and_free_body_exchange_momentum_exactly():
    """No gravity, no cables, no fixed walls: a disc stream hits a free plate that turns and
    recoils; the total linear momentum of particles + body is conserved to round-off."""
    key = jax.random.PRNGKey(0)
    parts = dj.generate.lattice_discs(key, 30, (-0.05, 0.02), 0.1, 4e-3, 6e-3, gap=0.02)
    parts = parts.replace(vel=jnp.tile(jnp.asarray([[0.1, -0.8]]), (parts.n, 1)))
    plate = bar((0.0, 0.0), half=0.08)
    bodies = dj.make_bodies([[0.0, 0.0]], free=[[1, 1, 1]], mass=[0.02], inertia=[0.02 * 0.16**2 / 12],
                            free_vel=[[0.0, 0.1, 0.5]])
    params = dj.make_params(kn=2e4, mu=0.4, eps=0.4, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, 0.5 * dj.stable_timestep(parts, params), (-0.3, -0.3), (0.3, 0.3), walls=plate)

    def momentum(state, params):
        p, b = state.particles, state.bodies
        return jnp.sum(p.mass[:, None] * p.vel, axis=0) + b.mass[0] * b.v_ref[0]

    res = dj.run(parts, params, cfg, 3000, walls=plate, bodies=bodies, observe=momentum, record_every=100,
                 max_overlap=0.2)
    b = res.state.bodies
    assert float(jnp.abs(b.q[0, 2])) > 1e-3  # the plate was hit and turned
    p0 = np.sum(np.asarray(parts.mass)[:, None] * np.asarray(parts.vel), axis=0) + 0.02 * np.array([0.0, 0.1])
    np.testing.assert_allclose(res.records, np.broadcast_to(p0, res.records.shape), rtol=0,
                               atol=1e-12 * np.abs(p0).max())


@functools.lru_cache(maxsize=1)
def bed():
    W = 0.04
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(3), 120, (0.0, 0.0), W, 1.6e-3, 2.4e-3, gap=0.02)
    params = dj.make_params(kn=2e4, mu=0.4, eps=0.3)
    walls = dj.box_walls((0.0, 0.0), (W, 0.06), open_top=True)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (W + 1e-3, 0.1), walls=walls)
    res = dj.run(parts, params, cfg, 8000, walls=walls)
    p = res.state.particles
    return p.replace(vel=0 * p.vel, omega=0 * p.omega), params, walls, W


@pytest.mark.slow
def test_free_plate_comes_to_rest_on_a_bed_with_its_weight_carried():
    parts, params, box, W = bed()
    top = float(np.max(parts.pos[:, 1] + parts.radius))
    c = np.array([W / 2, top + 2e-3])
    plate = bar(c, half=0.3 * W)
    m = 0.05
    bodies = dj.make_bodies([c], free=[[1, 1, 1]], mass=[m], inertia=[m * (0.6 * W) ** 2 / 12])
    walls = dj.join_walls(box, plate)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (W + 1e-3, 0.1), walls=walls)

    def obs(state, params):
        b = state.bodies
        return {"force": b.force[0], "q_dot": b.q_dot[0]}

    res = dj.run(parts, params, cfg, 20_000, walls=walls, bodies=bodies, observe=obs, record_every=100, max_overlap=0.2)
    rec = res.records
    assert np.mean(rec["force"][-50:, 1]) == pytest.approx(m * G, rel=0.005)
    assert np.max(np.abs(rec["q_dot"][-10:, :2])) < 1e-3  # at rest


def one_body_obs(state, params):
    b = state.bodies
    return {"ref": b.ref[0], "angle": b.angle[0], "v": b.v_ref[0], "tension": b.cables.tension[0],
            "a": state.walls.a[-1]}


def one_body(free=(1, 1, 0), inertia=0.0, free_vel=(0.0, 0.0, 0.0), k=1e3, c=0.0, lengths=(100.0,) * 3,
             times=(0.0, 1.0, 2.0), n=20_000, trajectory=None):
    """A 1 kg body (a 0.2 m bar centred on it) at the origin on one cable to an anchor 1 m
    above, whose rest length runs through ``lengths`` at ``times`` (three knots in every test,
    and the same shapes, so that they share one compiled program); records every 100 steps
    of 1e-4 s. ``trajectory``: a path to write an H5MD trajectory to, a frame per chunk."""
    cables = dj.make_cables([0], [[0.0, 0.0]], [[0.0, 1.0]], k, c, lengths=[lengths], times=[times])
    bodies = dj.make_bodies([[0.0, 0.0]], free=[free], mass=[1.0], inertia=[inertia], free_vel=[free_vel],
                            cables=cables)
    parts, ledge = far_disc(2.5, 5.5)
    walls = dj.join_walls(ledge, bar((0.0, 0.0)))
    params = dj.make_params(kn=1e4, mu=0.3, eps=0.5)
    cfg = dj.make_config(parts, 1e-4, (-3.0, -3.0), (3.0, 6.0), walls=walls)
    writer = None if trajectory is None else dj.io.trajectory.TrajectoryWriter(trajectory, parts, cfg, walls, bodies)
    try:
        return dj.run(parts, params, cfg, n, walls=walls, bodies=bodies, observe=one_body_obs, record_every=100,
                      callback=None if writer is None else writer.append).records
    finally:
        if writer is not None:
            writer.close()


@pytest.mark.slow  # compile-heavy; the long suite runs it
def test_free_body_falls_and_spins_as_a_rigid_body():
    """Gravity alone (the cable far too long to pull): the centre of mass follows
    x0 + v0 t + g t^2 / 2, the angle w0 t, and the bar turns rigidly about the centre
    (velocity Verlet is exact for this motion)."""
    v0, w0 = np.array([0.3, 9.0]), 2.0
    rec = one_body(free=(1, 1, 1), inertia=0.1, free_vel=(*v0, w0))
    t = 1e-2 * np.arange(1, 201)[:, None]
    ref = v0 * t + 0.5 * np.array([0.0, -G]) * t * t
    np.testing.assert_allclose(rec["ref"], ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(rec["angle"], w0 * t[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(rec["v"], v0 + np.array([0.0, -G]) * t, rtol=0, atol=1e-10)
    turn = w0 * t
    np.testing.assert_allclose(rec["a"], ref - 0.1 * np.concatenate([np.cos(turn), np.sin(turn)], axis=1), atol=1e-10)
    assert np.all(rec["tension"] == 0.0)


def test_cable_holds_a_hanging_body_at_its_static_extension(tmp_path):
    """... and the trajectory file records the cable's tension."""
    import h5py

    k = 1e3
    path = tmp_path / "hanging.h5"
    rec = one_body(k=k, c=2 * np.sqrt(k * 1.0) * 0.5, lengths=[1.0] * 3, trajectory=path)  # half critical damping
    assert rec["ref"][-1, 1] == pytest.approx(-G / k, rel=1e-6)
    assert rec["tension"][-1] == pytest.approx(G, rel=1e-6)
    with h5py.File(path, "r") as f:
        tension = f["observables/bodies/tension/value"][()]
    assert tension.shape[1] == 1 and tension[-1, 0] == rec["tension"][-1]


def test_slack_cable_pushes_nothing():
    """A cable 0.5 m longer than the span: the body falls freely until the cable is taut."""
    rec = one_body(k=1e3, c=10.0, lengths=[1.5] * 3)
    t = 100 * 1e-4 * np.arange(1, 31)  # to 0.3 s, before it has fallen 0.5 m
    np.testing.assert_allclose(rec["ref"][:30, 1], -0.5 * G * t * t, atol=1e-12)
    assert np.all(rec["tension"][:30] == 0.0) and rec["tension"].max() > 0


def test_winch_hauls_the_body_at_the_scheduled_rate():
    """A stiff, damped cable hauled in at 0.2 m/s from t = 0.5 s: the body rises at 0.2 m/s
    and the tension is its weight (no acceleration once steady)."""
    k = 1e5
    times, lengths = winch_lengths(1.0 + G / k, [0.0, 0.5, 3.0], [0.0, -0.2])
    rec = one_body(k=k, c=2 * np.sqrt(k), lengths=lengths, times=times)
    late = slice(-50, None)  # t = 1.5 .. 2 s
    np.testing.assert_allclose(rec["v"][late, 1], 0.2, rtol=1e-6)
    np.testing.assert_allclose(rec["tension"][late], G, rtol=1e-5)


def test_a_dropped_body_is_an_error_naming_it():
    """A cable rigged 5 m too long lets the body fall out of the domain."""
    with pytest.raises(dj.SimulationError, match="free body 0 at .* left the domain"):
        one_body(lengths=[6.0] * 3)


@pytest.mark.slow
def test_cable_gradients_match_finite_differences():
    """d(height after 0.15 s of a damped bounce)/d(stiffness, start velocity) against central differences."""
    cables = dj.make_cables([0], [[0.0, 0.0]], [[0.0, 1.0]], 800.0, 5.0)
    bodies = dj.make_bodies([[0.0, 0.0]], free=[[1, 1, 0]], mass=[1.0], cables=cables)
    parts, ledge = far_disc(1.5, 1.5)
    params = dj.make_params(kn=1e4, mu=0.3, eps=0.5)
    cfg = dj.make_config(parts, 1e-4, (-2.0, -3.0), (2.0, 2.0), walls=ledge)
    state = dj.init_state(parts, ledge, params, cfg, bodies)

    @jax.jit
    def height(k, v0):
        b = state.bodies
        b = b.replace(cables=b.cables.replace(stiffness=jnp.reshape(k, (1,))), q_dot=b.q_dot.at[0, 1].set(v0))
        fin, _ = dj.rollout(state.replace(bodies=b), params, cfg, 1500)
        return fin.bodies.ref[0, 1]

    theta = (jnp.asarray(800.0), jnp.asarray(0.5))
    grads = jax.jacfwd(height, argnums=(0, 1))(*theta)  # forward mode: one compile
    for i, h in ((0, 1e-3), (1, 1e-5)):
        up, dn = list(theta), list(theta)
        up[i] = up[i] + h
        dn[i] = dn[i] - h
        fd = (height(*up) - height(*dn)) / (2 * h)
        assert abs(float(fd)) > 1e-6
        assert float(grads[i]) == pytest.approx(float(fd), rel=1e-5)


def test_bad_free_bodies_and_cables_are_named():
    with pytest.raises(ValueError, match="free body 0 needs a mass"):
        dj.make_bodies([[0.0, 0.0]], free=[[1, 1, 0]])
    with pytest.raises(ValueError, match="inertia"):
        dj.make_bodies([[0.0, 0.0]], free=[[0, 0, 1]], mass=[1.0])
    with pytest.raises(ValueError, match="prescribed motion"):
        dj.make_bodies([[0.0, 0.0]], free=[[1, 0, 0]], mass=[1.0], vel=[[1.0, 0.0]])
    with pytest.raises(ValueError, match="Cables.body"):
        dj.make_bodies([[0.0, 0.0]], cables=dj.make_cables([1], [[0.0, 0.0]], [[0.0, 1.0]], 1e3))
    far = dj.make_cables([0], [[0.5, 0.0]], [[0.0, 1.0]], 1e3)
    bodies = dj.make_bodies([[0.0, 0.0]], free=[[1, 1, 0]], mass=[1.0], cables=far)
    with pytest.raises(ValueError, match="cable 0 is attached at .* outside body 0"):
        dj.validate.validate_bodies(bodies, bar((0.0, 0.0)))


def test_wire_mass_properties_of_a_square_frame():
    """A square wire of side a: centre of mass at its centre, I = m a^2 / 3 (four rods)."""
    from dem_jax.scenarios.dragline import wire_mass_properties

    a, m = 2.0, 3.0
    pts = np.array([[0, 0], [a, 0], [a, a], [0, a], [0, 0]], float) + [1.0, -1.0]
    cm, inertia = wire_mass_properties(pts, m)
    np.testing.assert_allclose(cm, [1.0 + a / 2, -1.0 + a / 2], atol=1e-12)
    assert inertia == pytest.approx(m * a * a / 3, rel=1e-12)


def test_dragline_settings_are_checked_at_the_door():
    from dem_jax.scenarios.dragline import Dragline

    with pytest.raises(ValueError, match="bucket"):
        Dragline(bucket="clamshell")
    with pytest.raises(ValueError, match="lift_time"):
        Dragline(lift_time=12.0, duration=10.0)
    with pytest.raises(ValueError, match="sizes"):
        Dragline(sizes=(0.3, 0.1))
    with pytest.raises(ValueError, match="wear_window"):
        Dragline(wear_window=(5.0, 7.0))  # past the lift at 6 s


@pytest.mark.slow
def test_a_small_dragline_fill_stitches_its_wear_window_and_wears_the_lip_most():
    """A 10 m bed: the fill runs to the impact window, steps through it counting impacts and
    runs on; the records are continuous (one every record_every steps, the window's
    included), the bucket ends with material in it, the wear along the bucket (the impacts'
    Finnie wear and the dissipated power's) is non-negative, and the dissipated power wears
    the first metre from the lip tip most, as in the seed's Figure 15. (Where the impacts of
    one small bed over 0.8 s wear most varies from run to run.)"""
    from dem_jax.scenarios import dragline as dg

    dl = dg.Dragline(bed_length=10.0, bed_depth=1.2, sizes=(0.15, 0.25), duration=4.0, lift_time=2.5)
    bed, _ = dg.prepare(dl, jax.random.PRNGKey(0))
    out = dg.fill(dl, bed)
    n = dl.n_steps // dl.record_every
    np.testing.assert_allclose(out["t"], (np.arange(n) + 1) * dl.record_every * dl.dt, rtol=1e-12)
    assert out["drag"].shape == out["mass"].shape == (n,) and np.all(np.isfinite(out["drag"]))
    assert out["final_mass"] > 0.02
    s = out["wear"]["s"]
    for kind in ("impact", "dissipated"):
        w = out["wear"][kind]["wear"]
        assert np.all(w >= 0) and out["wear"][kind]["peak"] > 0
    w = out["wear"]["dissipated"]["wear"]
    per_metre = [w[(s >= a) & (s < a + 1)].mean() for a in range(int(s.max()))]
    assert np.argmax(per_metre) == 0, per_metre
    assert out["peak_wear"] == out["wear"]["impact"]["peak"]
    assert out["wear"]["dissipated"]["peak"] > out["wear"]["impact"]["peak"]  # sliding adds to the impacts


def test_free_bodies_and_cables_round_trip_through_a_checkpoint_group(tmp_path):
    """Every leaf of a free body on cables is written and read back; a group from before free
    bodies (no free DOFs, no cables) reads as a body with none."""
    import h5py

    from dem_jax.io import checkpoint

    cables = dj.make_cables([0, 0], [[0.1, 0.0], [-0.1, 0.0]], [[0.0, 1.0], [0.5, 1.0]], [1e3, 2e3], 5.0,
                            lengths=[[1.0, 0.8], [1.2, 1.1]], times=[[0.0, 1.0], [0.0, 2.0]])
    b = dj.make_bodies([[0.0, 0.0]], free=[[1, 1, 1]], mass=[2.0], inertia=[0.1], free_vel=[[0.1, 0.2, 0.3]],
                       cables=cables)
    with h5py.File(tmp_path / "b.h5", "w") as f:
        checkpoint._write(f.create_group("b"), b)
    with h5py.File(tmp_path / "b.h5", "r") as f:
        back = checkpoint._read(f["b"])
    for x, y in zip(jax.tree_util.tree_leaves(b), jax.tree_util.tree_leaves(back)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    with h5py.File(tmp_path / "b.h5", "a") as f:
        for name in ("free", "inertia", "q", "q_dot", "q_acc", "cables"):
            del f["b"][name]
    with h5py.File(tmp_path / "b.h5", "r") as f:
        old = checkpoint._read(f["b"])
    assert old.cables.n == 0 and float(jnp.sum(old.free)) == 0.0 and old.q.shape == (1, 3)
