"""Fits of recorded time series: the tumbler's decaying sinusoid (seed, section 10).

The centroid of one material in a tumbler behaves as

    c(t) = c0 + A exp(-gamma t) cos(2 pi t / T + phi)                 (seed, section 10)

with the mixing (decay) rate gamma and the exchange period T (the seed quotes both per
revolution: t in revolutions). :func:`fit_decaying_sinusoid` starts from a host-side grid
search (FFT peak for T, a grid over gamma with the linear parameters solved exactly) and then
takes Levenberg-Marquardt steps in JAX. With a fixed number of steps the fit is a smooth
function of the data, so gradients of gamma and T flow back into the simulation
(differentiable form); run to convergence it is the plain least-squares fit. The start is a
constant for differentiation (it only picks the basin).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def decaying_sinusoid(p, t):
    """c(t) for p = (c0, A, gamma, omega, phi); omega = 2 pi / T."""
    c0, a, gamma, omega, phi = p[0], p[1], p[2], p[3], p[4]
    return c0 + a * jnp.exp(-gamma * t) * jnp.cos(omega * t + phi)


def initial_guess(t, y, n_grid: int = 120) -> np.ndarray:
    """Host: (c0, A, gamma, omega, phi) from a grid over (gamma, omega) with the linear
    parameters (c0 and the cosine and sine amplitudes) solved exactly at each node: the best
    node starts the Levenberg-Marquardt steps. omega spans 1/4 to len(t)/4 cycles over the
    record, gamma 0 to 20 e-foldings over it."""
    t, y = np.asarray(t, np.float64), np.asarray(y, np.float64)
    if t.ndim != 1 or t.shape != y.shape or len(t) < 8:
        raise ValueError(f"fit_decaying_sinusoid: t and y must be 1-D of equal length >= 8; got {t.shape}, {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("fit_decaying_sinusoid: t and y must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("fit_decaying_sinusoid: t must be strictly increasing")
    span = t[-1] - t[0]
    s = t - t[0]
    gammas = np.linspace(0.0, 20.0 / span, n_grid)
    omegas = 2 * np.pi / span * np.geomspace(0.25, max(1.0, len(t) / 4), n_grid)
    e = np.exp(-gammas[:, None, None] * s)  # (G, 1, n)
    basis = np.stack([np.broadcast_to(np.ones_like(s), (n_grid, n_grid, len(s))),
                      e * np.cos(omegas[None, :, None] * s), e * np.sin(omegas[None, :, None] * s)], axis=-1)
    gram = np.einsum("gwnk,gwnl->gwkl", basis, basis) + 1e-12 * np.eye(3)
    coef = np.linalg.solve(gram, np.einsum("gwnk,n->gwk", basis, y)[..., None])[..., 0]
    err = np.sum((np.einsum("gwnk,gwk->gwn", basis, coef) - y) ** 2, axis=-1)
    g, w = np.unravel_index(np.argmin(err), err.shape)
    c0, ca, cb = coef[g, w]
    gamma, omega = gammas[g], omegas[w]
    # ca cos(w s) + cb sin(w s) = amp cos(w s + psi) with s = t - t0; shift the phase to t
    amp = np.hypot(ca, cb) * np.exp(gamma * t[0])
    phi = np.arctan2(-cb, ca) - omega * t[0]
    return np.array([c0, amp, gamma, omega, phi])


def lm_steps(p, t, y, steps: int, damping: float = 1e-3):
    """``steps`` Levenberg-Marquardt steps from p (jittable, differentiable in t, y)."""

    def residual(q):
        return decaying_sinusoid(q, t) - y

    def step(q, _):
        r = residual(q)
        jac = jax.jacfwd(residual)(q)
        jtj = jac.T @ jac
        lhs = jtj + damping * jnp.diag(jnp.diag(jtj)) + 1e-30 * jnp.eye(5, dtype=q.dtype)
        return q - jnp.linalg.solve(lhs, jac.T @ r), None

    return jax.lax.scan(step, p, None, length=steps)[0]


def fit_decaying_sinusoid(t, y, steps: int = 30, start=None) -> dict:
    """Fit c(t) = c0 + A exp(-gamma t) cos(2 pi t / T + phi) to samples y at times t.

    Args:
      t: (n,) increasing times (the unit of T and 1 / gamma). y: (n,) the signal.
      steps: Levenberg-Marquardt steps after the grid-search start; ``y`` may be a traced
        array (then pass ``start``, computed on the host from concrete data, or it is computed
        from ``jax.lax.stop_gradient`` of concrete values).
      start: optional (5,) start (c0, A, gamma, omega, phi).
    Returns: {"gamma", "period", "amplitude", "offset", "phase", "rms"} (jax scalars).
    """
    if start is None:
        start = initial_guess(np.asarray(jax.lax.stop_gradient(t)), np.asarray(jax.lax.stop_gradient(y)))
    y = jnp.asarray(y)
    t = jnp.asarray(t, y.dtype)
    p = lm_steps(jnp.asarray(start, y.dtype), t, y, steps)
    rms = jnp.sqrt(jnp.mean((decaying_sinusoid(p, t) - y) ** 2))
    return {"offset": p[0], "amplitude": p[1], "gamma": p[2], "period": 2 * jnp.pi / p[3], "phase": p[4], "rms": rms}
