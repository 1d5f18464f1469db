"""Pair force law: linear spring-dashpot normal force, Coulomb-limited tangential spring.

Seed (Cleary), section 2:
  eq. (2)  F_n = k_n dx + C_n v_n,  C_n = 2 gamma sqrt(m_ij k_n),
           gamma = -ln eps / sqrt(pi^2 + ln^2 eps),  m_ij = m_i m_j / (m_i + m_j)
  eq. (3)  F_t = min(mu |F_n|, |k_t xi + C_t v_t|),  xi = integral of v_t over the contact.

Conventions for one contact seen from particle i (all 2-D):
  n = unit vector from i towards its partner, t = (-n_y, n_x);
  overlap = r_i + r_j - |x_j - x_i| (> 0 in contact);
  v_n = -(v_rel . n) the approach speed (> 0 when closing), v_rel = velocity of the partner's
  surface relative to i's surface at the contact point;
  v_t = v_rel . t (includes the spin terms).
The force on i is ``-F_n n + F_t t`` and its torque ``r_i F_t``. The partner row computes the
same scalars F_n, F_t (n and t flip sign), so Newton's third law holds to round-off.

The normal force is not clamped: while a contact separates F_n may turn slightly attractive,
which is what the analytic restitution mapping of eq. (2) assumes.
When sliding, xi is reset so that k_t xi + C_t v_t equals the Coulomb-limited force (the rule
LAMMPS gran/hooke/history uses).
"""

from __future__ import annotations

import jax.numpy as jnp


def pair_forces(nx, ny, overlap, touching, vx, vy, spin, m_eff, xi, kn, kt, gamma, ct_ratio, mu, dt):
    """Forces of a batch of contacts (any common shape).

    Args:
      nx, ny: unit normal from i towards the partner.
      overlap: [m]; touching: bool, overlap > 0 and a real slot.
      vx, vy: [m/s] partner velocity minus i's velocity (centre / wall point velocities).
      spin: [m/s] omega_i r_i + omega_j r_j (the rotational part of the surface velocity).
      m_eff: [kg] reduced mass (m_i for a wall contact).
      xi: [m] tangential spring before this step.
      kn, kt: [N/m]; gamma: damping ratio from eps; ct_ratio: C_t / C_n; mu: friction.
      dt: [s].
    Returns:
      fx, fy: [N] force on i (zero where not touching); ft: [N] signed tangential force
      (torque on i is r_i * ft); fn: [N] normal force (signed, unclamped);
      xi_new: [m] updated spring (zero where not touching);
      loss: [W] power dissipated by the contact: C_n v_n^2 + C_t v_t^2 while sticking, the
      friction power F_t v_t while sliding (zero where not touching; unused outputs cost
      nothing under jit).
    """
    tx, ty = -ny, nx
    vn = -(vx * nx + vy * ny)
    vt = vx * tx + vy * ty - spin
    cn = 2.0 * gamma * jnp.sqrt(m_eff * kn)  # eq. (2) damping
    ct = ct_ratio * cn
    fn = kn * overlap + cn * vn  # eq. (2), repulsive on approach
    fn = jnp.where(touching, fn, 0.0)
    xi = jnp.where(touching, xi + vt * dt, 0.0)  # incremental spring of eq. (3)
    trial = kt * xi + ct * vt
    limit = mu * jnp.abs(fn)
    sliding = touching & (jnp.abs(trial) > limit)
    # The Coulomb limit of eq. (3), as selects rather than a clip: the derivative is then the
    # sticking one at |trial| = limit and exactly zero off contact. (A clip averages the sides
    # at ties, and every slot off contact at rest, trial = limit = 0, is one: it gave padding
    # and separated slots a tangential force tangent.)
    ft = jnp.where(sliding, jnp.sign(trial) * limit, jnp.where(touching, trial, 0.0))
    # Reset the spring to the limit while sliding; guard the division for kt = 0.
    safe_kt = jnp.where(kt > 0, kt, 1.0)
    xi = jnp.where(sliding & (kt > 0), (ft - ct * vt) / safe_kt, xi)
    xi = jnp.where(touching, xi, 0.0)
    fx = -fn * nx + ft * tx
    fy = -fn * ny + ft * ty
    loss = jnp.where(touching, cn * vn * vn + jnp.where(sliding, ft * vt, ct * vt * vt), 0.0)
    return fx, fy, ft, fn, xi, loss
