"""Periodic domains: a disc crossing the x seam keeps its contact and its tangential history, and
moves exactly as the same disc far from the seam (translation invariance); pairs colliding
across the y and z seams collide as they would inside."""

import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj

L = 0.02
R = 1e-3
G = (9.81 * np.sin(np.deg2rad(15)), -9.81 * np.cos(np.deg2rad(15)))  # a 15 degree incline


def rolling_run(x0):
    probe = dj.make_discs([[x0, R]], R)
    y0 = R - float(probe.mass[0]) * -G[1] / 1e4  # resting overlap
    parts = dj.make_discs([[x0, y0]], R, vel=[[0.2, 0.0]], omega=[-0.2 / R])
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5, gravity=G)
    walls = dj.make_walls([[0.0, 0.0]], [[L, 0.0]])  # the floor spans the period
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (0.0, -0.005), (L, 0.01), periodic_x=True, walls=walls)

    def obs(s, p):
        c = s.contacts
        on_floor = (c.wall_pid == 0) & (c.wall_sid == 0)
        return {"xi": jnp.sum(jnp.where(on_floor, c.wall_xi, 0.0)), "listed": jnp.any(on_floor),
                "pos": s.particles.pos[0], "vel": s.particles.vel[0], "omega": s.particles.omega[0]}

    return dj.run(parts, params, cfg, 3000, walls=walls, observe=obs, record_every=10).records


def test_disc_crossing_the_seam_keeps_contact_and_spring():
    near = rolling_run(L - 3 * R)  # crosses the seam within the run
    far = rolling_run(0.5 * L - 3 * R)
    x = near["pos"][:, 0]
    assert np.any(np.diff(x) < -0.5 * L)  # it wrapped around
    assert np.all(near["listed"])  # never lost its floor contact
    assert np.all(np.abs(near["xi"][5:]) > 0)  # static friction holds a spring throughout
    np.testing.assert_allclose(near["xi"], far["xi"], rtol=1e-9, atol=1e-16)
    np.testing.assert_allclose(near["vel"], far["vel"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(near["omega"], far["omega"], rtol=1e-9)
    shift = (x - far["pos"][:, 0] - 0.5 * L) % L
    np.testing.assert_allclose(np.minimum(shift, L - shift), 0.0, atol=1e-9)


def seam_collision(dim, axis, shift):
    """Two particles with friction colliding obliquely across ``axis``'s seam of a domain periodic
    along every axis (no walls, no gravity), the pair moved by ``shift`` along it:
    (positions, velocities, spins, total momentum) per record."""
    side = 0.02
    centre = np.full(dim, 0.5 * side)
    centre[axis] = shift
    offset = np.zeros(dim)
    offset[axis] = 1.1 * R
    offset[(axis + 1) % dim] = 0.4 * R  # oblique: the tangential spring and the spins take part
    pos = np.mod(np.stack([centre - offset, centre + offset]), side)
    vel = np.zeros((2, dim))
    vel[0, axis], vel[1, axis] = 0.3, -0.1
    axes = {f"periodic_{a}": True for a in "xyz"[:dim]}
    if dim == 3:
        parts = dj.make_spheres(pos, R, vel=vel)
        params = dj.make_params("linear", kn=1e4, mu=0.5, eps=0.5, gravity=(0.0, 0.0, 0.0))
    else:
        parts = dj.make_discs(pos, R, vel=vel)
        params = dj.make_params(kn=1e4, mu=0.5, eps=0.5, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (0.0,) * dim, (side,) * dim, **axes)

    def obs(s, p):
        q = s.particles
        return {"pos": q.pos, "vel": q.vel, "omega": q.omega, "momentum": jnp.sum(q.mass[:, None] * q.vel, axis=0)}

    return dj.run(parts, params, cfg, 400, observe=obs, record_every=10).records


@pytest.mark.parametrize("dim,axis", [(2, 1), (3, 1), (3, 2)])
def test_collision_across_a_seam_equals_one_inside(dim, axis):
    """Periodic y (and z in 3-D): a pair meeting across the seam collides exactly as the same
    pair half a period away, and the momentum stays put."""
    side = 0.02
    across, inside = seam_collision(dim, axis, 0.0), seam_collision(dim, axis, 0.5 * side)
    assert np.linalg.norm(across["vel"][-1, 0] - across["vel"][0, 0]) > 0.1  # they collided
    np.testing.assert_allclose(across["vel"], inside["vel"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(across["omega"], inside["omega"], rtol=1e-9, atol=1e-9)
    gap = across["pos"] - inside["pos"]
    gap[..., axis] += 0.5 * side
    np.testing.assert_allclose(np.mod(gap + 0.5 * side, side) - 0.5 * side, 0.0, atol=1e-12)
    np.testing.assert_allclose(across["momentum"] - across["momentum"][0], 0.0, atol=1e-15)
    assert np.all((across["pos"] >= 0) & (across["pos"] < side))  # wrapped back into the box
