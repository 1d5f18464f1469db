"""The stable-timestep rule (seed, section 2; DESIGN.md).

The collision time t_c comes from the contact model (the linear spring-dashpot's is
t_c = pi / sqrt((k_n / m_ij) (1 - gamma^2)), dem_jax.contact.collision_time). Rule: dt = t_c / n_c with n_c in [20, 50] for the shortest collision, and
dt <= 0.1 d_min / (n_s U_max) for n_s steps between neighbour searches.
(The seed's printed formula lost the inverse on the first term; this is the intended one.)
"""

from __future__ import annotations

import numpy as np

from .contact import collision_time, model_of  # noqa: F401  (collision_time: the linear model's t_c)

MIN_STEPS_PER_COLLISION = 20


def shortest_collision_time(particles, params, impact_speed=None) -> float:
    """t_c [s] of the stiffest, lightest, most elastic contact the system can have, as the
    contact model of ``params`` computes it.

    Pairs use m_ij = m_min / 2 and R* = r_min / 2 (two of the smallest particles; a single
    particle has no pair, its wall contact m_ij = m_min, R* = r_min). ``impact_speed`` [m/s]:
    the largest approach speed, for laws whose collision time depends on it (Hertz).
    """
    act = np.asarray(particles.active)
    mass = np.asarray(particles.mass)[act]
    r_min = float(np.asarray(particles.radius)[act].min())
    pair = mass.size > 1
    m_min = float(mass.min())
    return model_of(params).shortest_collision_time(params, m_min / 2 if pair else m_min, r_min / 2 if pair else r_min,
                                                    impact_speed)


def stable_timestep(particles, params, steps_per_collision: int = 25, rebuild_every=None, u_max=None,
                    impact_speed=None) -> float:
    """The largest dt [s] the rule allows.

    Args:
      steps_per_collision: n_c (20..50).
      rebuild_every, u_max: with both given, also dt <= 0.1 d_min / (n_s U_max).
      impact_speed: [m/s] the largest approach speed of two particles (required by the Hertz
        law, whose collisions shorten as impacts get faster).
    """
    if not MIN_STEPS_PER_COLLISION <= steps_per_collision:
        raise ValueError(f"steps_per_collision={steps_per_collision} must be >= {MIN_STEPS_PER_COLLISION}")
    dt = shortest_collision_time(particles, params, impact_speed) / steps_per_collision
    if rebuild_every and u_max:
        r = np.asarray(particles.radius)[np.asarray(particles.active)]
        dt = min(dt, 0.1 * 2 * float(r.min()) / (rebuild_every * float(u_max)))
    return dt
