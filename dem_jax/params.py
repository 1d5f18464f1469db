"""Contact parameters: the differentiable leaves of a simulation.

Everything here is traced: new values never recompile, and ``jax.grad`` / ``jax.jvp`` flow
through every field. Per material pair tables are indexed ``[material_i, material_j]`` for
particle-particle contacts and ``[particle_material, wall_material]`` for wall contacts.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .struct import pytree_dataclass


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


def make_params(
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
    """Build ContactParams; scalars broadcast to full tables.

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
        v = np.asarray(v, np.float64)
        try:
            return jnp.asarray(np.broadcast_to(v, shape), dtype)
        except ValueError:
            raise ValueError(f"ContactParams.{name}: shape {v.shape} does not fit {shape}") from None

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
