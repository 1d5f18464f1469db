"""Small builders shared by the tests."""

import numpy as np

import dem_jax as dj


def two_disc_collision(eps, mass_ratio=1.0, kn=1e5, steps_per_collision=25, r=1e-3, v0=0.5, gap_steps=2.0):
    """Head-on collision of two discs (disc 1 is ``mass_ratio`` times heavier).

    The discs start ``gap_steps`` steps of closing travel apart. Returns (e_out, t_contact / t_c).
    """
    rho = np.array([2500.0, 2500.0 * mass_ratio])
    probe = dj.make_discs([[-r, 0], [r, 0]], r, density=rho)
    m = np.asarray(probe.mass)
    m_eff = m[0] * m[1] / (m[0] + m[1])
    t_c = float(dj.collision_time(kn, m_eff, eps))
    dt = t_c / steps_per_collision
    gap = gap_steps * 2 * v0 * dt
    parts = dj.make_discs([[-r - gap / 2, 0], [r + gap / 2, 0]], r, density=rho, vel=[[v0, 0], [-v0, 0]])
    params = dj.make_params(kn=kn, mu=0.0, eps=eps, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, dt, (-0.01, -0.01), (0.01, 0.01), rebuild_every=1, max_neighbors=2)
    n = int(2 * steps_per_collision + 2 * gap_steps + 10)
    res = dj.run(parts, params, cfg, n, observe=_pos_vel, record_every=1)
    x, v = res.records["pos"][:, :, 0], res.records["vel"][:, :, 0]
    e_out = (v[-1, 1] - v[-1, 0]) / (2 * v0)
    g = np.concatenate([[gap], x[:, 1] - x[:, 0] - 2 * r])
    return e_out, _contact_duration(g, dt) / t_c


def wall_collision(eps, kn=1e5, steps_per_collision=25, r=1e-3, v0=0.5, gap_steps=2.0):
    """A disc hitting a fixed floor segment head on. Returns (e_out, t_contact / t_c)."""
    probe = dj.make_discs([[0, 0]], r)
    t_c = float(dj.collision_time(kn, float(probe.mass[0]), eps))
    dt = t_c / steps_per_collision
    y0 = r + gap_steps * v0 * dt
    parts = dj.make_discs([[0.0, y0]], r, vel=[[0.0, -v0]])
    walls = dj.make_walls([[-0.01, 0.0]], [[0.01, 0.0]])
    params = dj.make_params(kn=kn, mu=0.0, eps=eps, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, dt, (-0.01, -0.01), (0.01, 0.01), rebuild_every=1, max_neighbors=1)
    n = int(2 * steps_per_collision + 2 * gap_steps + 10)
    res = dj.run(parts, params, cfg, n, walls=walls, observe=_pos_vel, record_every=1)
    y, vy = res.records["pos"][:, 0, 1], res.records["vel"][:, 0, 1]
    g = np.concatenate([[y0 - r], y - r])
    return vy[-1] / v0, _contact_duration(g, dt) / t_c


def _pos_vel(state, params):
    return {"pos": state.particles.pos, "vel": state.particles.vel}


def _contact_duration(gap, dt):
    """Time between the linearly interpolated zero crossings of a gap series sampled every dt."""
    inside = np.flatnonzero(gap < 0)
    i0, i1 = inside[0], inside[-1]
    t_in = (i0 - 1) + gap[i0 - 1] / (gap[i0 - 1] - gap[i0])
    t_out = i1 + gap[i1] / (gap[i1] - gap[i1 + 1])
    return (t_out - t_in) * dt
