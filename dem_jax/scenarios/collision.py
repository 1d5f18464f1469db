"""Head-on binary collisions: the restitution and contact time a run recovers (seed, section 2:
"If the integration is accurate then the coefficient of restitution from which the damping
coefficient was chosen should be recovered").
"""

from __future__ import annotations

import math

import numpy as np

from ..contact import collision_time, make_params
from ..particles import make_discs
from ..simulate import run
from ..state import make_config, make_walls


def _pos_vel(state, params):
    return {"pos": state.particles.pos, "vel": state.particles.vel}


def _contact_duration(gap, dt):
    """Time between the linearly interpolated zero crossings of a gap series sampled every dt."""
    inside = np.flatnonzero(gap < 0)
    i0, i1 = inside[0], inside[-1]
    t_in = (i0 - 1) + gap[i0 - 1] / (gap[i0 - 1] - gap[i0])
    t_out = i1 + gap[i1] / (gap[i1] - gap[i1 + 1])
    return (t_out - t_in) * dt


def kn_for_contact_time(contact_time, m_eff, eps) -> float:
    """The normal stiffness [N/m per m of depth] with which a contact of effective mass m_eff
    [kg/m] and restitution eps lasts ``contact_time`` [s] (t_c goes like 1 / sqrt(kn) at fixed
    mass and eps, the damping being set from eps)."""
    return (float(collision_time(1.0, m_eff, eps)) / contact_time) ** 2


def _stiffness(kn, contact_time, m_eff, eps):
    """(kn, t_c): ``kn`` as given, or the one whose contact lasts ``contact_time``."""
    if contact_time is not None:
        kn = kn_for_contact_time(contact_time, m_eff, eps)
    return kn, float(collision_time(kn, m_eff, eps))


def _n_steps(steps_per_collision, gap_steps):
    # the same count for every gap up to 3 steps, so one compiled run serves them
    return int(2 * steps_per_collision + 2 * max(3, math.ceil(gap_steps)) + 10)


def two_discs(eps, mass_ratio=1.0, kn=1e5, steps_per_collision=25, r=1e-3, v0=0.5, gap_steps=2.0, contact_time=None):
    """Two equal-size discs (disc 1 ``mass_ratio`` times heavier) meeting head on at 2 v0.

    They start ``gap_steps`` steps of closing travel apart (the fraction sets where in a step
    the contact begins). With ``contact_time`` [s], kn is chosen so that the contact lasts that
    long: the time step, and so the compiled run, is then the same for every eps and mass
    ratio. Returns (recovered eps, contact duration / t_c).
    """
    rho = np.array([2500.0, 2500.0 * mass_ratio])
    m = np.asarray(make_discs([[-r, 0], [r, 0]], r, density=rho).mass, np.float64)
    kn, t_c = _stiffness(kn, contact_time, m[0] * m[1] / (m[0] + m[1]), eps)
    dt = t_c / steps_per_collision
    gap = gap_steps * 2 * v0 * dt
    parts = make_discs([[-r - gap / 2, 0], [r + gap / 2, 0]], r, density=rho, vel=[[v0, 0], [-v0, 0]])
    params = make_params(kn=kn, mu=0.0, eps=eps, gravity=(0.0, 0.0))
    cfg = make_config(parts, dt, (-0.01, -0.01), (0.01, 0.01), max_neighbors=2)
    n = _n_steps(steps_per_collision, gap_steps)
    rec = run(parts, params, cfg, n, observe=_pos_vel, record_every=1).records
    x, v = rec["pos"][:, :, 0], rec["vel"][:, :, 0]
    g = np.concatenate([[gap], x[:, 1] - x[:, 0] - 2 * r])
    return (v[-1, 1] - v[-1, 0]) / (2 * v0), _contact_duration(g, dt) / t_c


def disc_on_wall(eps, kn=1e5, steps_per_collision=25, r=1e-3, v0=0.5, gap_steps=2.0, contact_time=None):
    """A disc hitting a fixed floor segment head on (``contact_time`` as in :func:`two_discs`).
    Returns (recovered eps, duration / t_c)."""
    m = float(make_discs([[0, 0]], r).mass[0])
    kn, t_c = _stiffness(kn, contact_time, m, eps)
    dt = t_c / steps_per_collision
    y0 = r + gap_steps * v0 * dt
    parts = make_discs([[0.0, y0]], r, vel=[[0.0, -v0]])
    walls = make_walls([[-0.01, 0.0]], [[0.01, 0.0]])
    params = make_params(kn=kn, mu=0.0, eps=eps, gravity=(0.0, 0.0))
    cfg = make_config(parts, dt, (-0.01, -0.01), (0.01, 0.01), max_neighbors=1, walls=walls)
    n = _n_steps(steps_per_collision, gap_steps)
    rec = run(parts, params, cfg, n, walls=walls, observe=_pos_vel, record_every=1).records
    y, vy = rec["pos"][:, 0, 1], rec["vel"][:, 0, 1]
    g = np.concatenate([[y0 - r], y - r])
    return vy[-1] / v0, _contact_duration(g, dt) / t_c
