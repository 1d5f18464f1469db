"""The linear law with rolling resistance (contact model "linear-rolling").

Normal and tangential forces are the linear model's (seed eqs. 2-3, :mod:`dem_jax.contact.linear`).
On top, an elastic-plastic rolling spring resists the relative rotation of the two surfaces
(the "type C" model of Ai et al. 2011 without its dashpot, LIGGGHTS' ``epsd2``):

  k_r = k_t R^2,  R = r_i r_j / (r_i + r_j) (a wall: R = r_i),
  M_r(t + dt) = M_r(t) - k_r (omega_i - omega_j) dt,   |M_r| <= mu_r R |F_n|,

the torque M_r acting on i (and -M_r on j). While the limit holds M_r it dissipates
|M_r (omega_i - omega_j)|. A disc rolling on a floor at the limit decelerates at
(2/3) mu_r g; on an incline it rests while tan(theta) <= mu_r. mu_r (particle pairs, (M, M))
and mu_r_wall (particle-wall, (M, W)) are per-material-pair tables like mu and eps.

The slot history is (xi, M_r): the tangential spring [m] and the rolling moment [N m].

In 3-D (spheres) M_r is a vector in the tangent plane, the rolling part of the relative spin
(its twist about n left out, as LIGGGHTS' ``epsd2`` does):

  w_roll = w_rel - (w_rel . n) n,   M_r(t + dt) = P_n M_r(t) + k_r w_roll dt,   |M_r| <= mu_r R |F_n|,

with P_n the projection onto the current tangent plane (as the tangential spring is turned,
:func:`~dem_jax.contact.linear.coulomb_spring_3d`); the slot history is (xi (3), M_r (3)). A
sphere rolling on a floor at the limit decelerates at (5/7) mu_r g; on an incline it rests
while tan(theta) <= mu_r.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..checks import broadcast_table
from ..struct import pytree_dataclass
from .base import ContactModel, ContactResponse, register
from .linear import LINEAR, ContactParams, _table, make_linear_params, pair_forces


@pytree_dataclass
class RollingParams:
    """The linear model's parameters plus rolling friction.

    linear: :class:`~dem_jax.contact.linear.ContactParams` (kn, kt, ct_ratio, mu, eps, the
      wall tables, gravity).
    mu_r: (M, M) [-] particle-particle rolling friction, >= 0.
    mu_r_wall: (M, W) [-] particle-wall rolling friction, >= 0.
    """

    linear: ContactParams
    mu_r: jnp.ndarray
    mu_r_wall: jnp.ndarray

    @property
    def gravity(self):
        return self.linear.gravity

    @property
    def n_materials(self) -> int:
        return self.linear.n_materials

    @property
    def n_wall_materials(self) -> int:
        return self.linear.n_wall_materials


def make_rolling_params(kn=1e6, kt=None, ct_ratio=0.5, mu=0.5, eps=0.5, mu_wall=None, eps_wall=None, mu_r=0.0,
                        mu_r_wall=None, gravity=(0.0, -9.81), n_materials=None, n_wall_materials=None,
                        dtype=None) -> RollingParams:
    """RollingParams; scalars broadcast to tables, ``mu_r_wall`` defaults to ``mu_r`` (the
    others as :func:`~dem_jax.contact.linear.make_linear_params`)."""
    linear = make_linear_params(kn=kn, kt=kt, ct_ratio=ct_ratio, mu=mu, eps=eps, mu_wall=mu_wall, eps_wall=eps_wall,
                                gravity=gravity, n_materials=n_materials, n_wall_materials=n_wall_materials, dtype=dtype)
    dtype = linear.kn.dtype
    mu_r = np.asarray(mu_r, np.float64)
    mu_r_wall = (mu_r if mu_r.ndim == 0 else mu_r[:, :1]) if mu_r_wall is None else np.asarray(mu_r_wall, np.float64)

    return RollingParams(linear=linear, mu_r=broadcast_table(mu_r, linear.mu.shape, dtype, "RollingParams.mu_r"),
                         mu_r_wall=broadcast_table(mu_r_wall, linear.mu_wall.shape, dtype, "RollingParams.mu_r_wall"))


class LinearRolling(ContactModel):
    """The linear law (seed eqs. 2-3) with an elastic-plastic rolling spring."""

    name = "linear-rolling"
    params_type = RollingParams
    history_shape = (2,)
    history_shape_3d = (6,)
    make_params = staticmethod(make_rolling_params)

    def validate(self, params) -> None:
        LINEAR.validate(params.linear)
        for name in ("mu_r", "mu_r_wall"):
            v = np.asarray(getattr(params, name))
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"RollingParams.{name} must be finite and >= 0; got min {v.min()}")
        if not np.allclose(np.asarray(params.mu_r), np.asarray(params.mu_r).T):
            raise ValueError("RollingParams.mu_r must be a symmetric (M, M) table")

    def pair_values(self, params, mat_i, mat_j):
        return dict(LINEAR.pair_values(params.linear, mat_i, mat_j), mu_r=_table(params.mu_r, mat_i, mat_j))

    def wall_values(self, params, mat_p, mat_w):
        return dict(LINEAR.wall_values(params.linear, mat_p, mat_w), mu_r=_table(params.mu_r_wall, mat_p, mat_w))

    def response(self, values, geometry, kin, history, dt) -> ContactResponse:
        touching = geometry.touching
        fn, ft, xi, loss = pair_forces(kin.vn, kin.vt, geometry.overlap, touching, kin.m_eff, history[..., 0],
                                       values["kn"], values["kt"], values["gamma"], values["ct_ratio"], values["mu"], dt)
        r = geometry.r_eff
        k_r = values["kt"] * r * r
        trial = jnp.where(touching, history[..., 1] + k_r * kin.w_rel * dt, 0.0)  # w_rel = omega_j - omega_i
        limit = values["mu_r"] * r * jnp.abs(fn)
        rolling = touching & (jnp.abs(trial) > limit)
        moment = jnp.where(rolling, jnp.sign(trial) * limit, trial)
        loss = loss + jnp.where(rolling, jnp.abs(moment * kin.w_rel), 0.0)
        return ContactResponse(fn=fn, ft=ft, history=jnp.stack([xi, moment], axis=-1), dissipation=loss, torque=moment)

    def elastic_energy(self, values, geometry, history):
        r = geometry.r_eff
        k_r = values["kt"] * r * r
        spring = LINEAR.elastic_energy(values, geometry, history[..., 0])
        safe = jnp.where(k_r > 0, k_r, 1.0)
        return spring + jnp.where(geometry.touching & (k_r > 0), 0.5 * history[..., 1] ** 2 / safe, 0.0)

    def response_3d(self, values, geometry, kin, history, dt) -> ContactResponse:
        lin = LINEAR.response_3d(values, geometry, kin, history[..., :3], dt)
        touching, n, r = geometry.touching, geometry.n, geometry.r_eff
        on = touching[..., None]
        k_r = (values["kt"] * r * r)[..., None]
        w_roll = kin.w_rel - jnp.sum(kin.w_rel * n, axis=-1, keepdims=True) * n  # w_rel = omega_j - omega_i
        old = history[..., 3:]
        trial = jnp.where(on, old - jnp.sum(old * n, axis=-1, keepdims=True) * n + k_r * w_roll * dt, 0.0)
        limit = values["mu_r"] * r * jnp.abs(lin.fn)
        size = jnp.sqrt(jnp.sum(trial * trial, axis=-1))
        rolling = touching & (size > limit)
        moment = trial * jnp.where(rolling, limit / jnp.where(rolling, size, 1.0), 1.0)[..., None]
        loss = lin.dissipation + jnp.where(rolling, jnp.sum(moment * w_roll, axis=-1), 0.0)
        return ContactResponse(fn=lin.fn, ft=lin.ft, history=jnp.concatenate([lin.history, moment], axis=-1),
                               dissipation=loss, torque=moment)

    def elastic_energy_3d(self, values, geometry, history):
        r = geometry.r_eff
        k_r = values["kt"] * r * r
        spring = LINEAR.elastic_energy_3d(values, geometry, history[..., :3])
        safe = jnp.where(k_r > 0, k_r, 1.0)
        stored = 0.5 * jnp.sum(history[..., 3:] ** 2, axis=-1) / safe
        return spring + jnp.where(geometry.touching & (k_r > 0), stored, 0.0)

    def shortest_collision_time(self, params, m_eff: float, r_eff=None, speed=None) -> float:
        return LINEAR.shortest_collision_time(params.linear, m_eff)


LINEAR_ROLLING = register(LinearRolling())
