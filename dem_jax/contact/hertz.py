"""Hertz-Mindlin (no-slip) with a Coulomb-capped tangential spring (contact model "hertz", 3-D).

The normal and tangential stiffnesses grow with the contact's size, and the damping comes from
the restitution as in LIGGGHTS' ``hertz`` model (Tsuji-type damping):

  Y* = 1 / ((1 - nu_i^2) / Y_i + (1 - nu_j^2) / Y_j)
  G* = 1 / (2 (2 - nu_i)(1 + nu_i) / Y_i + 2 (2 - nu_j)(1 + nu_j) / Y_j)
  a = sqrt(R* delta),  S_n = 2 Y* a,  S_t = 8 G* a
  F_n = 4/3 Y* a delta + gamma_n v_n,   gamma_n = 2 sqrt(5/6) beta sqrt(S_n m*)
  F_t = -min(mu |F_n|, |S_t xi + gamma_t v_t|),  gamma_t = 2 sqrt(5/6) beta sqrt(S_t m*)
  beta = -ln e / sqrt(ln^2 e + pi^2)

with R* = r_i r_j / (r_i + r_j) and m* = m_i m_j / (m_i + m_j) (a wall contact: the wall's
Young's modulus and Poisson ratio, R* = r_i, m* = m_i). The spring xi is the same incremental,
plane-projected spring as the linear model's (:func:`dem_jax.contact.linear.coulomb_spring_3d`),
with the stiffness S_t of the current overlap. The restitution this damping gives is close to,
not exactly, the e it was set with; docs/three-d.md gives the measured values.

Parameters per material: Young's modulus and Poisson ratio (M,) for particles and (W,) for
walls; restitution and friction per pair, (M, M) and (M, W).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..checks import broadcast_table, require_finite
from ..struct import pytree_dataclass
from .base import ContactModel, ContactResponse, register
from .linear import _table, coulomb_spring_3d, damping_ratio, validate_friction_restitution

_SQRT_5_6 = float(np.sqrt(5.0 / 6.0))


@pytree_dataclass
class HertzParams:
    """Hertz-Mindlin contact parameters.

    youngs: (M,) [Pa] Young's modulus of each particle material. poisson: (M,) [-] Poisson ratio.
    mu: (M, M) [-] friction. eps: (M, M) [-] restitution, in (0, 1].
    youngs_wall: (W,) [Pa], poisson_wall: (W,) [-] of each wall material.
    mu_wall: (M, W) [-]. eps_wall: (M, W) [-] in (0, 1].
    gravity: (3,) [m/s^2].
    """

    youngs: jnp.ndarray
    poisson: jnp.ndarray
    mu: jnp.ndarray
    eps: jnp.ndarray
    youngs_wall: jnp.ndarray
    poisson_wall: jnp.ndarray
    mu_wall: jnp.ndarray
    eps_wall: jnp.ndarray
    gravity: jnp.ndarray

    @property
    def n_materials(self) -> int:
        return self.mu.shape[0]

    @property
    def n_wall_materials(self) -> int:
        return self.mu_wall.shape[1]


def make_hertz_params(youngs=5e6, poisson=0.3, mu=0.5, eps=0.5, youngs_wall=None, poisson_wall=None, mu_wall=None,
                      eps_wall=None, gravity=(0.0, 0.0, -9.81), n_materials=None, n_wall_materials=None,
                      dtype=None) -> HertzParams:
    """HertzParams; scalars broadcast to tables. The wall's modulus, Poisson ratio, friction and
    restitution default to the (first) particle material's."""
    dtype = dtype or jnp.zeros(()).dtype
    arrays = [np.asarray(v, np.float64) for v in (youngs, poisson, mu, eps)]
    m = n_materials or max([1] + [a.shape[0] for a in arrays if a.ndim])
    youngs_wall = np.asarray(youngs, np.float64).reshape(-1)[:1] if youngs_wall is None else youngs_wall
    poisson_wall = np.asarray(poisson, np.float64).reshape(-1)[:1] if poisson_wall is None else poisson_wall
    mu_wall = (np.asarray(mu, np.float64) if np.ndim(mu) == 0 else np.asarray(mu)[:, :1]) if mu_wall is None else mu_wall
    eps_wall = (np.asarray(eps, np.float64) if np.ndim(eps) == 0 else np.asarray(eps)[:, :1]) if eps_wall is None else eps_wall
    walls = [np.asarray(v, np.float64) for v in (youngs_wall, poisson_wall)]
    w = n_wall_materials or max([1] + [a.shape[0] for a in walls if a.ndim] +
                                [np.asarray(a).shape[1] for a in (mu_wall, eps_wall) if np.ndim(a) == 2])

    def table(v, shape, name):
        return broadcast_table(v, shape, dtype, f"HertzParams.{name}")

    return HertzParams(
        youngs=table(youngs, (m,), "youngs"), poisson=table(poisson, (m,), "poisson"),
        mu=table(mu, (m, m), "mu"), eps=table(eps, (m, m), "eps"),
        youngs_wall=table(youngs_wall, (w,), "youngs_wall"), poisson_wall=table(poisson_wall, (w,), "poisson_wall"),
        mu_wall=table(mu_wall, (m, w), "mu_wall"), eps_wall=table(eps_wall, (m, w), "eps_wall"),
        gravity=jnp.asarray(gravity, dtype),
    )


def effective_moduli(y_i, nu_i, y_j, nu_j):
    """(Y*, G*) [Pa] of a contact between two materials (Young's modulus, Poisson ratio)."""
    y_eff = 1.0 / ((1 - nu_i**2) / y_i + (1 - nu_j**2) / y_j)
    g_eff = 1.0 / (2 * (2 - nu_i) * (1 + nu_i) / y_i + 2 * (2 - nu_j) * (1 + nu_j) / y_j)
    return y_eff, g_eff


def hertz_collision_time(y_eff, r_eff, m_eff, speed):
    """[s] duration of an elastic Hertz impact at approach speed ``speed`` [m/s]:
    2.87 (m*^2 / (R* Y*^2 v))^(1/5) (host, numpy)."""
    return 2.87 * (np.asarray(m_eff, np.float64) ** 2 / (r_eff * np.asarray(y_eff, np.float64) ** 2 * speed)) ** 0.2


def _root(x, touching):
    """sqrt(x) where touching, 0 elsewhere; the double where keeps derivatives finite at x = 0."""
    return jnp.where(touching, jnp.sqrt(jnp.where(touching, x, 1.0)), 0.0)


def _pick1(table, i):
    """Per-contact lookup of an (M,) table; a table of one is used as a scalar (no gather)."""
    return table[0] if table.shape == (1,) else table[i]


class HertzMindlin(ContactModel):
    """Hertz normal force, Mindlin no-slip tangential stiffness, LIGGGHTS-type damping (3-D)."""

    name = "hertz"
    params_type = HertzParams
    history_shape = None
    history_shape_3d = (3,)
    make_params = staticmethod(make_hertz_params)

    def validate(self, params) -> None:
        for name in ("youngs", "poisson", "mu", "eps", "youngs_wall", "poisson_wall", "mu_wall", "eps_wall", "gravity"):
            require_finite(f"HertzParams.{name}", getattr(params, name))
        for name in ("youngs", "youngs_wall"):
            v = np.asarray(getattr(params, name))
            if np.any(v <= 0):
                raise ValueError(f"HertzParams.{name} must be > 0 [Pa]; got min {v.min()}")
        for name in ("poisson", "poisson_wall"):
            v = np.asarray(getattr(params, name))
            if np.any(v <= -1) or np.any(v >= 0.5):
                raise ValueError(f"HertzParams.{name} must lie in (-1, 0.5); got {v.min()}..{v.max()}")
        validate_friction_restitution(params)

    def pair_values(self, params, mat_i, mat_j):
        y_eff, g_eff = effective_moduli(_pick1(params.youngs, mat_i), _pick1(params.poisson, mat_i),
                                        _pick1(params.youngs, mat_j), _pick1(params.poisson, mat_j))
        return dict(y_eff=y_eff, g_eff=g_eff, beta=damping_ratio(_table(params.eps, mat_i, mat_j)),
                    mu=_table(params.mu, mat_i, mat_j))

    def wall_values(self, params, mat_p, mat_w):
        y_eff, g_eff = effective_moduli(_pick1(params.youngs, mat_p), _pick1(params.poisson, mat_p),
                                        _pick1(params.youngs_wall, mat_w), _pick1(params.poisson_wall, mat_w))
        return dict(y_eff=y_eff, g_eff=g_eff, beta=damping_ratio(_table(params.eps_wall, mat_p, mat_w)),
                    mu=_table(params.mu_wall, mat_p, mat_w))

    @staticmethod
    def _contact_radius(geometry):
        """a = sqrt(R* delta) where touching (0 elsewhere, finite derivatives)."""
        return _root(geometry.r_eff * geometry.overlap, geometry.touching)

    def response_3d(self, values, geometry, kin, history, dt) -> ContactResponse:
        touching = geometry.touching
        a = self._contact_radius(geometry)
        s_n, s_t = 2.0 * values["y_eff"] * a, 8.0 * values["g_eff"] * a
        g_n = 2.0 * _SQRT_5_6 * values["beta"] * _root(s_n * kin.m_eff, touching)
        g_t = 2.0 * _SQRT_5_6 * values["beta"] * _root(s_t * kin.m_eff, touching)
        fn = jnp.where(touching, 2.0 / 3.0 * s_n * geometry.overlap + g_n * kin.vn, 0.0)
        ft, xi, loss_t, _ = coulomb_spring_3d(kin.vt, history, geometry.n, touching, s_t, g_t,
                                              values["mu"] * jnp.abs(fn), dt)
        loss = jnp.where(touching, g_n * kin.vn * kin.vn, 0.0) + loss_t
        return ContactResponse(fn=fn, ft=ft, history=xi, dissipation=loss)

    def elastic_energy_3d(self, values, geometry, history):
        a = self._contact_radius(geometry)
        overlap = jnp.where(geometry.touching, geometry.overlap, 0.0)
        normal = 8.0 / 15.0 * values["y_eff"] * a * overlap**2  # the work of 4/3 Y* sqrt(R*) delta^(3/2)
        return normal + 0.5 * 8.0 * values["g_eff"] * a * jnp.sum(history**2, -1)

    def shortest_collision_time(self, params, m_eff: float, r_eff=None, speed=None) -> float:
        if r_eff is None or speed is None:
            raise ValueError("the Hertz collision time depends on the impact speed: pass impact_speed [m/s] (the "
                             "largest approach speed of two particles) to dem_jax.stable_timestep")
        y, nu = np.asarray(params.youngs, np.float64), np.asarray(params.poisson, np.float64)
        yw, nuw = np.asarray(params.youngs_wall, np.float64), np.asarray(params.poisson_wall, np.float64)
        y_pair = effective_moduli(y[:, None], nu[:, None], y[None, :], nu[None, :])[0].max()
        y_wall = effective_moduli(y[:, None], nu[:, None], yw[None, :], nuw[None, :])[0].max()
        return float(hertz_collision_time(max(y_pair, y_wall), r_eff, m_eff, max(speed, 1e-6)))


HERTZ = register(HertzMindlin())
