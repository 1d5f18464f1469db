"""The stable-timestep rule (seed, section 2; DESIGN.md).

Collision time of the linear spring-dashpot: t_c = pi / sqrt((k_n / m_ij) (1 - gamma^2)).
Rule: dt = t_c / n_c with n_c in [20, 50] for the shortest collision, and
dt <= 0.1 d_min / (n_s U_max) for n_s steps between neighbour searches.
(The seed's printed formula lost the inverse on the first term; this is the intended one.)
"""

from __future__ import annotations

import numpy as np

MIN_STEPS_PER_COLLISION = 20


def collision_time(kn, m_eff, eps):
    """t_c [s] of a linear spring-dashpot contact of stiffness kn [N/m], reduced mass m_eff [kg]."""
    log_e = np.log(np.asarray(eps, np.float64))
    gamma = -log_e / np.sqrt(np.pi**2 + log_e**2)
    return np.pi / np.sqrt(np.asarray(kn, np.float64) / np.asarray(m_eff, np.float64) * (1 - gamma**2))


def shortest_collision_time(particles, params) -> float:
    """t_c of the stiffest, lightest, most elastic contact the system can have.

    Particle pairs use m_ij = m_min / 2 (two lightest particles; a single particle has no
    pair), walls m_ij = m_min; the most elastic eps gives the shortest t_c.
    """
    mass = np.asarray(particles.mass)[np.asarray(particles.active)]
    m_min = float(mass.min())
    m_eff = m_min / 2 if mass.size > 1 else m_min
    eps_max = max(float(np.max(params.eps)), float(np.max(params.eps_wall)))
    return float(collision_time(params.kn, m_eff, eps_max))


def stable_timestep(particles, params, steps_per_collision: int = 25, rebuild_every=None, u_max=None) -> float:
    """The largest dt [s] the rule allows.

    Args:
      steps_per_collision: n_c (20..50).
      rebuild_every, u_max: with both given, also dt <= 0.1 d_min / (n_s U_max).
    """
    if not MIN_STEPS_PER_COLLISION <= steps_per_collision:
        raise ValueError(f"steps_per_collision={steps_per_collision} must be >= {MIN_STEPS_PER_COLLISION}")
    dt = shortest_collision_time(particles, params) / steps_per_collision
    if rebuild_every and u_max:
        r = np.asarray(particles.radius)[np.asarray(particles.active)]
        dt = min(dt, 0.1 * 2 * float(r.min()) / (rebuild_every * float(u_max)))
    return dt
