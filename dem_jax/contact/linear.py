"""The linear spring-dashpot with a Coulomb-limited tangential spring (contact model "linear").

Seed (Cleary), section 2:
  eq. (2)  F_n = k_n dx + C_n v_n,  C_n = 2 gamma sqrt(m_ij k_n),
           gamma = -ln eps / sqrt(pi^2 + ln^2 eps),  m_ij = m_i m_j / (m_i + m_j)
  eq. (3)  F_t = min(mu |F_n|, |k_t xi + C_t v_t|),  xi = integral of v_t over the contact.

Conventions for one contact seen from particle i (all 2-D; dem_jax.forces assembles them):
  n = unit vector from i towards its partner, t = (-n_y, n_x);
  v_n = -(v_rel . n) the approach speed (> 0 when closing), v_rel = velocity of the partner's
  surface relative to i's surface at the contact point;
  v_t = v_rel . t (includes the spin terms).
The force on i is ``-F_n n + F_t t`` and its torque ``arm_i F_t``. The partner row computes the
same scalars F_n, F_t (n and t flip sign), so Newton's third law holds to round-off.

The normal force is not clamped: while a contact separates F_n may turn slightly attractive,
which is what the analytic restitution mapping of eq. (2) assumes.
When sliding, xi is reset so that k_t xi + C_t v_t equals the Coulomb-limited force (the rule
LAMMPS gran/hooke/history uses).

Parameters per material pair: (M, M) tables for particle pairs, (M, W) for particle-wall
contacts (indexed [particle_material, wall_material]); a wall contact uses m_ij = m_i.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..checks import broadcast_table, require_finite
from ..struct import pytree_dataclass
from .base import ContactModel, ContactResponse, register


@pytree_dataclass
class ContactParams:
    """Linear spring-dashpot with a Coulomb-limited tangential spring (seed eqs. 2-3).

    kn: () [N/m] normal spring stiffness.
    kt: () [N/m] tangential spring stiffness.
    ct_ratio: () [-] tangential dashpot C_t = ct_ratio * C_n.
    mu: (M, M) [-] particle-particle friction coefficient.
    eps: (M, M) [-] particle-particle coefficient of restitution, in (0, 1].
    mu_wall: (M, W) [-] particle-wall friction.
    eps_wall: (M, W) [-] particle-wall restitution, in (0, 1].
    gravity: (2,) [m/s^2].
    """

    kn: jnp.ndarray
    kt: jnp.ndarray
    ct_ratio: jnp.ndarray
    mu: jnp.ndarray
    eps: jnp.ndarray
    mu_wall: jnp.ndarray
    eps_wall: jnp.ndarray
    gravity: jnp.ndarray

    @property
    def n_materials(self) -> int:
        return self.mu.shape[0]

    @property
    def n_wall_materials(self) -> int:
        return self.mu_wall.shape[1]


def make_linear_params(
    kn=1e6,
    kt=None,
    ct_ratio=0.5,
    mu=0.5,
    eps=0.5,
    mu_wall=None,
    eps_wall=None,
    gravity=(0.0, -9.81),
    n_materials=None,
    n_wall_materials=None,
    dtype=None,
) -> ContactParams:
    """ContactParams of the linear model; scalars broadcast to full tables.

    kt defaults to 2/7 kn; mu_wall / eps_wall default to mu / eps (their first row/column
    when those are tables). Tables are given as (M, M) and (M, W) arrays.
    """
    dtype = dtype or jnp.zeros(()).dtype
    mu_a, eps_a = np.asarray(mu, np.float64), np.asarray(eps, np.float64)
    m = n_materials or max(mu_a.shape[0] if mu_a.ndim else 1, eps_a.shape[0] if eps_a.ndim else 1)
    mu_wall = mu_a if mu_wall is None and mu_a.ndim == 0 else mu_wall
    eps_wall = eps_a if eps_wall is None and eps_a.ndim == 0 else eps_wall
    if mu_wall is None:
        mu_wall = mu_a[:, :1]
    if eps_wall is None:
        eps_wall = eps_a[:, :1]
    mw, ew = np.asarray(mu_wall, np.float64), np.asarray(eps_wall, np.float64)
    w = n_wall_materials or max(mw.shape[1] if mw.ndim == 2 else 1, ew.shape[1] if ew.ndim == 2 else 1)

    def table(v, shape, name):
        return broadcast_table(v, shape, dtype, f"ContactParams.{name}")

    return ContactParams(
        kn=jnp.asarray(kn, dtype),
        kt=jnp.asarray(2.0 / 7.0 * np.asarray(kn) if kt is None else kt, dtype),
        ct_ratio=jnp.asarray(ct_ratio, dtype),
        mu=table(mu, (m, m), "mu"),
        eps=table(eps, (m, m), "eps"),
        mu_wall=table(mu_wall, (m, w), "mu_wall"),
        eps_wall=table(eps_wall, (m, w), "eps_wall"),
        gravity=jnp.asarray(gravity, dtype),
    )


def damping_ratio(eps):
    """gamma(eps) = -ln(eps) / sqrt(pi^2 + ln^2(eps)) (seed, section 2). eps in (0, 1]."""
    log_e = jnp.log(eps)
    return -log_e / jnp.sqrt(jnp.pi**2 + log_e**2)


def with_mu_eps(params: ContactParams, mu=None, eps=None) -> ContactParams:
    """params with every friction table (particle-particle and particle-wall) set to ``mu``
    and every restitution table to ``eps`` (None: unchanged). Traceable: mu and eps may be
    tracers, for derivatives with respect to one tied friction and one tied restitution."""
    full = lambda table, v: jnp.full(table.shape, v, table.dtype)
    out = params
    if mu is not None:
        out = out.replace(mu=full(params.mu, mu), mu_wall=full(params.mu_wall, mu))
    if eps is not None:
        out = out.replace(eps=full(params.eps, eps), eps_wall=full(params.eps_wall, eps))
    return out


def pair_forces(vn, vt, overlap, touching, m_eff, xi, kn, kt, gamma, ct_ratio, mu, dt):
    """Eqs. (2)-(3) on a batch of contacts (any common shape).

    Args:
      vn: [m/s] approach speed (> 0 closing); vt: [m/s] tangential slip (spin included).
      overlap: [m]; touching: bool, overlap > 0 and a real slot.
      m_eff: [kg] reduced mass (m_i for a wall contact).
      xi: [m] tangential spring before this step.
      kn, kt: [N/m]; gamma: damping ratio from eps; ct_ratio: C_t / C_n; mu: friction.
      dt: [s].
    Returns:
      fn: [N] normal force (signed, unclamped; zero where not touching); ft: [N] signed
      tangential force; xi_new: [m] updated spring (zero where not touching);
      loss: [W] power dissipated by the contact: C_n v_n^2 + C_t v_t^2 while sticking, the
      friction power F_t v_t while sliding (zero where not touching).
    """
    cn = 2.0 * gamma * jnp.sqrt(m_eff * kn)  # eq. (2) damping
    ct = ct_ratio * cn
    fn = kn * overlap + cn * vn  # eq. (2), repulsive on approach
    fn = jnp.where(touching, fn, 0.0)
    xi = jnp.where(touching, xi + vt * dt, 0.0)  # incremental spring of eq. (3)
    trial = kt * xi + ct * vt
    limit = mu * jnp.abs(fn)
    sliding = touching & (jnp.abs(trial) > limit)
    # The Coulomb limit of eq. (3), as selects rather than a clip: the derivative is then the
    # sticking one at |trial| = limit and exactly zero off contact (a clip averages the sides
    # at ties, and every slot off contact at rest, trial = limit = 0, is one).
    ft = jnp.where(sliding, jnp.sign(trial) * limit, jnp.where(touching, trial, 0.0))
    # Reset the spring to the limit while sliding; guard the division for kt = 0.
    safe_kt = jnp.where(kt > 0, kt, 1.0)
    xi = jnp.where(sliding & (kt > 0), (ft - ct * vt) / safe_kt, xi)
    xi = jnp.where(touching, xi, 0.0)
    loss = jnp.where(touching, cn * vn * vn + jnp.where(sliding, ft * vt, ct * vt * vt), 0.0)
    return fn, ft, xi, loss


def _norm3(v, mask):
    """|v| over the trailing axis of 3, zero (with a finite derivative) where not ``mask`` or v = 0."""
    v2 = jnp.sum(v * v, axis=-1)
    ok = mask & (v2 > 0)
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, v2, 1.0)), 0.0)


def coulomb_spring_3d(vt, xi, n, touching, kt, ct, limit, dt):
    """The tangential spring of eq. (3) in 3-D on a batch of contacts (vectors on a trailing axis of 3).

    The spring xi grows by vt dt and is then projected onto the current tangent plane (normal
    ``n``), as LAMMPS gran/hooke/history does, so that it turns with the contact. The trial
    force kt xi + ct vt is capped at ``limit`` = mu |F_n|; while sliding, xi is reset so that
    kt xi + ct vt equals the capped force.

    Args: vt (..., 3) [m/s] slip of the partner's surface relative to i's; xi (..., 3) [m];
      n (..., 3); touching (...) bool; kt, ct, limit broadcastable to (...) [N/m, N s/m, N]; dt [s].
    Returns: ft (..., 3) [N] the tangential force on i, xi (..., 3) after the step (zero where
      not touching), loss (...) [W] the tangential power dissipated, sliding (...) bool.
    """
    on = touching[..., None]
    xi = jnp.where(on, xi + vt * dt, 0.0)
    xi = xi - jnp.sum(xi * n, axis=-1, keepdims=True) * n
    kt, ct, limit = (jnp.asarray(v)[..., None] for v in (kt, ct, limit))
    trial = kt * xi + ct * vt
    size = _norm3(trial, touching)
    sliding = touching & (size > limit[..., 0])
    scale = jnp.where(sliding, limit[..., 0] / jnp.where(sliding, size, 1.0), 1.0)[..., None]
    ft = jnp.where(on, trial * scale, 0.0)
    safe_kt = jnp.where(kt > 0, kt, 1.0)
    xi = jnp.where(sliding[..., None] & (kt > 0), (ft - ct * vt) / safe_kt, xi)
    xi = jnp.where(on, xi, 0.0)
    loss = jnp.where(sliding, jnp.sum(ft * vt, -1), ct[..., 0] * jnp.sum(vt * vt, -1))
    return ft, xi, jnp.where(touching, loss, 0.0), sliding


def collision_time(kn, m_eff, eps):
    """t_c [s] of a linear spring-dashpot contact of stiffness kn [N/m], reduced mass m_eff [kg]:
    t_c = pi / sqrt((k_n / m_ij) (1 - gamma^2)) (seed, section 2). Host, numpy."""
    log_e = np.log(np.asarray(eps, np.float64))
    gamma = -log_e / np.sqrt(np.pi**2 + log_e**2)
    return np.pi / np.sqrt(np.asarray(kn, np.float64) / np.asarray(m_eff, np.float64) * (1 - gamma**2))


def validate_friction_restitution(params) -> None:
    """Host check of a model's friction and restitution tables (``mu``, ``eps`` (M, M),
    ``mu_wall``, ``eps_wall`` (M, W)): eps in (0, 1], mu >= 0, the particle tables symmetric;
    a ValueError naming the parameter pytree's field."""
    kind = type(params).__name__
    for name in ("eps", "eps_wall"):
        v = np.asarray(getattr(params, name))
        if np.any(v <= 0) or np.any(v > 1):
            raise ValueError(f"{kind}.{name} must lie in (0, 1]; got min {v.min()}, max {v.max()}")
    for name in ("mu", "mu_wall"):
        v = np.asarray(getattr(params, name))
        if np.any(v < 0):
            raise ValueError(f"{kind}.{name} must be >= 0; got min {v.min()}")
    for name in ("mu", "eps"):
        v = np.asarray(getattr(params, name))
        if not np.allclose(v, v.T):
            raise ValueError(f"{kind}.{name} must be a symmetric (M, M) table")


def _table(table, mi, mj):
    """Per-contact lookup of an (M, M') table; a 1x1 table is used as a scalar (no gather)."""
    if table.shape == (1, 1):
        return table[0, 0]
    return table[mi, mj]


class LinearSpringDashpot(ContactModel):
    """Seed eqs. (2)-(3): linear spring-dashpot normal force, Coulomb-capped tangential spring."""

    name = "linear"
    params_type = ContactParams
    history_shape = ()
    history_shape_3d = (3,)
    make_params = staticmethod(make_linear_params)

    def validate(self, params) -> None:
        for name in ("kn", "kt", "ct_ratio", "mu", "eps", "mu_wall", "eps_wall", "gravity"):
            require_finite(f"ContactParams.{name}", getattr(params, name))
        if not float(params.kn) > 0:
            raise ValueError(f"ContactParams.kn must be > 0 [N/m]; got {float(params.kn)}")
        if not float(params.kt) >= 0:
            raise ValueError(f"ContactParams.kt must be >= 0 [N/m]; got {float(params.kt)}")
        if not float(params.ct_ratio) >= 0:
            raise ValueError(f"ContactParams.ct_ratio must be >= 0; got {float(params.ct_ratio)}")
        validate_friction_restitution(params)

    def pair_values(self, params, mat_i, mat_j):
        return self._values(params, params.eps, params.mu, mat_i, mat_j)

    def wall_values(self, params, mat_p, mat_w):
        return self._values(params, params.eps_wall, params.mu_wall, mat_p, mat_w)

    @staticmethod
    def _values(params, eps, mu, mi, mj):
        return dict(kn=params.kn, kt=params.kt, gamma=damping_ratio(_table(eps, mi, mj)),
                    ct_ratio=params.ct_ratio, mu=_table(mu, mi, mj))

    def response(self, values, geometry, kin, history, dt) -> ContactResponse:
        fn, ft, xi, loss = pair_forces(kin.vn, kin.vt, geometry.overlap, geometry.touching, kin.m_eff, history,
                                       values["kn"], values["kt"], values["gamma"], values["ct_ratio"], values["mu"], dt)
        return ContactResponse(fn=fn, ft=ft, history=xi, dissipation=loss)

    def elastic_energy(self, values, geometry, history):
        overlap = jnp.where(geometry.touching, geometry.overlap, 0.0)
        return 0.5 * values["kn"] * overlap**2 + 0.5 * values["kt"] * history**2

    def response_3d(self, values, geometry, kin, history, dt) -> ContactResponse:
        touching = geometry.touching
        cn = 2.0 * values["gamma"] * jnp.sqrt(kin.m_eff * values["kn"])  # eq. (2) damping
        fn = jnp.where(touching, values["kn"] * geometry.overlap + cn * kin.vn, 0.0)
        ft, xi, loss_t, _ = coulomb_spring_3d(kin.vt, history, geometry.n, touching, values["kt"],
                                              values["ct_ratio"] * cn, values["mu"] * jnp.abs(fn), dt)
        loss = jnp.where(touching, cn * kin.vn * kin.vn, 0.0) + loss_t
        return ContactResponse(fn=fn, ft=ft, history=xi, dissipation=loss)

    def elastic_energy_3d(self, values, geometry, history):
        overlap = jnp.where(geometry.touching, geometry.overlap, 0.0)
        return 0.5 * values["kn"] * overlap**2 + 0.5 * values["kt"] * jnp.sum(history**2, -1)

    def shortest_collision_time(self, params, m_eff: float, r_eff=None, speed=None) -> float:
        eps_max = max(float(np.max(params.eps)), float(np.max(params.eps_wall)))
        return float(collision_time(params.kn, m_eff, eps_max))


LINEAR = register(LinearSpringDashpot())
