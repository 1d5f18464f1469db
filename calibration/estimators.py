"""Estimators of the derivative of an ensemble-mean outcome with respect to parameters.

Every estimator takes the same arguments and returns an :class:`Estimate`:

    estimate = smoothed(outcome, space, theta, members, ...)

* ``outcome(values, member) -> (L,)`` or ``((L,), flags)``: one simulator run, pure and
  vmappable: ``values`` a {name: traced scalar} of the parameters in ``space``, ``member`` one
  slice of ``members``; ``flags`` (the run's ``diag.flags``): a run that set one makes the
  estimator raise instead of averaging a failed run in.
* ``space``: the :class:`~calibration.transforms.ParameterSpace` of the parameters (their
  names and valid ranges); ``theta``: {name: value} the point.
* ``members``: a pytree with a leading member axis M (prepared states, keys...): the
  ensemble, the same one (common random numbers) at every evaluation an estimator makes.

The target is d E_members[outcome] / d theta at theta, an (L, P) Jacobian. Each estimator's
docstring states its bias; ``stderr`` is the standard error from the spread over members
(and perturbations); ``runs`` counts simulator runs of one member (a forward run is 1).

A perturbation that leaves a parameter's range, and a parameter on which the outcome does
not depend at all (every member's derivative exactly 0), are errors naming the parameter.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from dem_jax.compile_options import jit_forward

from .transforms import ParameterSpace

CLIP = 3.0  # Gaussian perturbations are cut at CLIP standard deviations
BATCHES = 5  # batch means for the Lyapunov exponents' standard errors


@dataclasses.dataclass(frozen=True)
class Estimate:
    """mean (L,) the ensemble-mean outcome at theta (None where the estimator does not run
    it); jacobian (L, P) d mean / d theta; stderr (L, P); runs: simulator runs per member
    (forward-run equivalents, a tangent or adjoint pass counted as one more); seconds: wall
    time; method: the estimator's name and knobs."""

    mean: np.ndarray
    jacobian: np.ndarray
    stderr: np.ndarray
    runs: float
    seconds: float
    method: str


def _values(space: ParameterSpace, theta: Mapping[str, float]) -> np.ndarray:
    missing = [n for n in space.names if n not in theta]
    if missing:
        raise ValueError(f"no value for parameter(s) {missing} of {list(space.names)}")
    return np.array([p.check(theta[p.name]) for p in space.params])


def _check_reach(space: ParameterSpace, x: np.ndarray, reach: np.ndarray, what: str) -> None:
    for p, v, r in zip(space.params, x, reach):
        if not (p.lo < v - r and v + r < p.hi):
            raise ValueError(f"{p.name}: the {what} reaches {v - r:.4g} .. {v + r:.4g}, outside the parameter's "
                             f"range ({p.lo}, {p.hi}); make it smaller or move theta")


def _check_depends(space: ParameterSpace, per_member: np.ndarray) -> None:
    """per_member (M, L, P): refuse a parameter whose every derivative is exactly 0."""
    dead = [p.name for i, p in enumerate(space.params) if not np.any(per_member[..., i])]
    if dead:
        raise ValueError(f"the outcome does not depend on {dead}: every member's derivative is exactly 0 (is the "
                         "parameter used by this outcome, or does the run end before it acts?)")


def _split(out):
    """(value (L,), flags) of an outcome's return (flags 0 when it gives none)."""
    value, flags = out if isinstance(out, tuple) else (out, jnp.zeros((), jnp.int32))
    return jnp.atleast_1d(value), flags


def _raise_flags(flags, what: str) -> None:
    flags = np.asarray(flags).ravel()
    if np.any(flags):
        from dem_jax.errors import merged_flags

        raise RuntimeError(f"{what}: {int(np.count_nonzero(flags))} of {flags.size} runs failed with "
                           f"{merged_flags(flags)!r}; no estimate from failed runs (make the runs succeed first)")


def _call(outcome, space: ParameterSpace):
    """outcome as a function of the parameter vector x (P,): x -> ((L,), flags)."""
    return lambda x, member: _split(outcome({n: x[i] for i, n in enumerate(space.names)}, member))


@functools.lru_cache(maxsize=32)
def _vmapped(outcome: Callable, space: ParameterSpace):
    """The jitted (forward options), vmapped outcome (one per outcome function: a second
    estimate of the same outcome at the same batch size reuses its program)."""
    return jit_forward(jax.vmap(_call(outcome, space)))


def _batched(outcome: Callable, space: ParameterSpace, what: str):
    """f(x (B, P), members (B, ...)) -> (B, L), one vmapped, jitted call; raises on failed runs."""
    run = _vmapped(outcome, space)

    def f(xs, members):
        value, flags = run(xs, members)
        _raise_flags(flags, what)
        return np.asarray(value)

    return f


def _tile(members, times: int):
    return jax.tree_util.tree_map(lambda a: jnp.concatenate([a] * times, axis=0), members)


def _count(members) -> int:
    return int(jax.tree_util.tree_leaves(members)[0].shape[0])


def _stats(per_member: np.ndarray):
    """(M, L, P) per-member estimates -> mean (L, P), stderr (L, P)."""
    m = per_member.shape[0]
    sd = per_member.std(axis=0, ddof=1) if m > 1 else np.full(per_member.shape[1:], np.inf)
    return per_member.mean(axis=0), sd / np.sqrt(m)


def finite_differences(outcome, space: ParameterSpace, theta, members, rel_step: float = 0.05) -> Estimate:
    """Central differences of the ensemble mean with common random numbers: every member is
    run at theta +- h_p e_p (h_p = rel_step |theta_p|), and the per-member differences are
    averaged. Bias: h^2 f''' / 6 of the ensemble mean (smooth there when members average out
    the chaos); cost 2 P runs per member (and one more for the mean at theta)."""
    t0 = time.perf_counter()
    x = _values(space, theta)
    h = rel_step * np.maximum(np.abs(x), 1e-12)
    _check_reach(space, x, h, f"finite-difference step (rel_step={rel_step})")
    m, p = _count(members), len(space)
    points = [x] + [x + s * h[i] * np.eye(p)[i] for i in range(p) for s in (1.0, -1.0)]
    xs = jnp.asarray(np.repeat(np.stack(points), m, axis=0))
    f = _batched(outcome, space, "finite differences")(xs, _tile(members, len(points)))  # (B, L)
    f = f.reshape(len(points), m, -1)
    per = np.stack([(f[1 + 2 * i] - f[2 + 2 * i]) / (2 * h[i]) for i in range(p)], axis=-1)  # (M, L, P)
    _check_depends(space, per)
    jac, se = _stats(per)
    return Estimate(f[0].mean(0), jac, se, float(len(points)), time.perf_counter() - t0,
                    f"finite differences (rel_step={rel_step})")


def smoothed(outcome, space: ParameterSpace, theta, members, perturbations: int = 8, rel_sigma: float = 0.05,
             seed: int = 0, regression: bool = False) -> Estimate:
    """Gaussian smoothing with antithetic pairs and common random numbers: K perturbations
    eps_k ~ N(0, I) per member (cut at CLIP), each member run at theta +- sigma eps_k (sigma_p =
    rel_sigma |theta_p|, all members and perturbations in one vmap), and

        g = mean over members, k of (f(theta + sigma eps_k) - f(theta - sigma eps_k)) / 2 eps_k / sigma

    (the antithetic pair is its own control variate: f(theta) cancels). ``regression``: the
    local linear regression of the 2K values of each member on sigma eps instead (the slope
    normalised by the sample covariance of the eps_k, not by its expectation: lower variance
    for few perturbations; needs K >= P). Bias: the derivative of the smoothed mean
    E[f(theta + sigma eps)], which differs from the derivative at theta by O(sigma^2 f'''); it
    is the quantity a calibration of a rough outcome wants. ``seed`` draws the eps_k. Cost 2 K
    runs per member. :func:`smoothed_both` gives both forms from the same runs."""
    p = len(space)
    if regression and perturbations < p:
        raise ValueError(f"regression needs perturbations >= the {p} parameters {list(space.names)}; got {perturbations}")
    plain, regressed = smoothed_both(outcome, space, theta, members, perturbations, rel_sigma, seed)
    return regressed if regression else plain


def smoothed_both(outcome, space: ParameterSpace, theta, members, perturbations: int = 8, rel_sigma: float = 0.05,
                  seed: int = 0) -> tuple:
    """(Gaussian smoothing, local regression) of :func:`smoothed` from one set of 2 K runs per
    member (the regression None when K < P); each Estimate's time is that of the shared runs."""
    t0 = time.perf_counter()
    x = _values(space, theta)
    sigma = rel_sigma * np.maximum(np.abs(x), 1e-12)
    _check_reach(space, x, CLIP * sigma, f"smoothing (rel_sigma={rel_sigma}, cut at {CLIP} sigma)")
    m, p = _count(members), len(space)
    eps = np.clip(np.random.default_rng(seed).standard_normal((perturbations, m, p)), -CLIP, CLIP)  # each member its own
    points = np.concatenate([x + sigma * eps, x - sigma * eps]).reshape(-1, p)  # (2 K M, P), member fastest
    f = _batched(outcome, space, "smoothing")(jnp.asarray(points), _tile(members, 2 * perturbations))
    f = f.reshape(2, perturbations, m, -1)  # (+-, K, M, L)
    diff = (f[0] - f[1]) / 2.0  # (K, M, L)
    per = {"Gaussian smoothing": np.einsum("kmp,kml->mlp", eps, diff) / perturbations / sigma}
    if perturbations >= p:
        # least squares of each member's diff_k on its eps_k (the symmetric design makes the intercept vanish)
        w = np.linalg.pinv(np.moveaxis(eps, 0, 1))  # (M, P, K)
        per["local regression"] = np.einsum("mpk,kml->mlp", w, diff) / sigma
    _check_depends(space, per["Gaussian smoothing"])
    seconds, mean = time.perf_counter() - t0, f.mean(axis=(0, 1)).mean(0)
    out = []
    for name in ("Gaussian smoothing", "local regression"):
        if name not in per:
            out.append(None)
            continue
        jac, se = _stats(per[name])
        out.append(Estimate(mean, jac, se, float(2 * perturbations), seconds,
                            f"{name} (K={perturbations}, rel_sigma={rel_sigma})"))
    return tuple(out)


def tangent(outcome, space: ParameterSpace, theta, members, mode: str = "forward") -> Estimate:
    """The exact derivative of each member's run, averaged over members: forward mode (P
    tangents carried with the run; the cheaper for few parameters) or ``mode="reverse"``
    (one adjoint pass per output). Bias: none for a run whose tangents stay bounded; through
    a chaotic run the exact per-member derivative grows exponentially with the horizon, and
    an outcome built with a gradient memory (``rollout(..., gradient_memory=tau)``) forgets
    the state's dependence on theta beyond about tau steps, which biases it towards 0 (the
    memory is the knob). Cost: 1 forward run plus P tangents (or L adjoints), counted as
    1 + P (1 + L)."""
    t0 = time.perf_counter()
    x = _values(space, theta)
    if mode not in ("forward", "reverse"):
        raise ValueError(f"mode={mode!r}: 'forward' or 'reverse'")
    run = _call(outcome, space)

    def value_and_aux(xv, m):
        out = run(xv, m)  # one run gives the value, the flags and (traced) the derivative
        return out[0], out

    jac = (jax.jacfwd if mode == "forward" else jax.jacrev)(value_and_aux, has_aux=True)
    per, (f, flags) = jax.jit(jax.vmap(jac, in_axes=(None, 0)))(jnp.asarray(x), members)
    _raise_flags(flags, f"{mode} tangents")
    per = np.asarray(per)  # (M, L, P)
    _check_depends(space, per)
    mean, se = _stats(per)
    extra = per.shape[2] if mode == "forward" else per.shape[1]
    return Estimate(np.asarray(f).mean(0), mean, se, 1.0 + extra, time.perf_counter() - t0, f"{mode} tangents")


def windowed(window_outcome, space: ParameterSpace, theta, starts) -> Estimate:
    """Windowed tangents: the exact forward-mode derivative of a short window run from each
    of many start states along steady trajectories (``starts``, a pytree with a leading axis
    W: states recorded from members; their dependence on theta is cut, as if each window
    started from the same state at theta +- d theta), averaged over windows.
    ``window_outcome(values, start) -> (L,)`` runs one window. Bias: the part of the
    derivative carried by the state at the window's start is dropped, so it misses the
    response that takes longer than the window to build up (the window length is the knob:
    long enough for that response, short enough that tangents do not grow). Cost: 1 forward
    run and P tangents per window, counted as 1 + P (per window, not per member). The
    standard error treats the windows as independent: windows close together on one
    trajectory are not, so space them by more than the outcome's correlation time."""
    e = tangent(window_outcome, space, theta, starts, mode="forward")
    return dataclasses.replace(e, method=f"windowed tangents (W={_count(starts)})")


ESTIMATORS = {"finite-differences": finite_differences, "smoothed": smoothed, "tangent": tangent, "windowed": windowed}


def _dynamic(state, tau: float, length: float):
    """The state's dynamic variables as one flat vector in metres: positions, springs and the
    bodies' free coordinates as they are, velocities times tau, angles times ``length``."""
    p, c, b = state.particles, state.contacts, state.bodies
    parts = [p.pos, p.vel * tau, p.angle * length, p.omega * tau * length, c.nbr_xi, c.wall_xi, b.s, b.s_dot * tau]
    return jnp.concatenate([jnp.ravel(v) for v in parts])


def _with_dynamic(state, z, tau: float, length: float):
    p, c, b = state.particles, state.contacts, state.bodies
    shapes = [p.pos, p.vel, p.angle, p.omega, c.nbr_xi, c.wall_xi, b.s, b.s_dot]
    scale = [1.0, tau, length, tau * length, 1.0, 1.0, 1.0, tau]
    out, at = [], 0
    for v, k in zip(shapes, scale):
        out.append(z[at:at + v.size].reshape(v.shape) / k)
        at += v.size
    pos, vel, angle, omega, xi, wxi, bs, bsd = out
    return state.replace(particles=p.replace(pos=pos, vel=vel, angle=angle, omega=omega),
                         contacts=c.replace(nbr_xi=xi, wall_xi=wxi), bodies=b.replace(s=bs, s_dot=bsd))


def lyapunov_exponents(state, params, config, directions: int = 4, blocks: int = 20, block_steps: int = 100,
                       seed: int = 0, steps_per_collision: float = 25.0) -> dict:
    """The leading Lyapunov exponents of a run from ``state``: ``directions`` tangent vectors
    of its dynamic variables (positions, velocities, angles, spins, tangential springs, the
    bodies' free coordinates) carried through ``blocks`` blocks of ``block_steps`` steps by
    forward mode and re-orthonormalised by QR after each; the exponents are the mean log
    growth of R's diagonal over the blocks after the first. The tangent norm measures every
    variable in metres (velocities times a contact duration, ``steps_per_collision`` dt;
    angles times the mean radius), which keeps the per-block growth free of the jumps a
    contact's stiffness would give it; the exponents themselves do not depend on the norm.

    Returns {"per_step": (k,) [1/step], "per_second": (k,) [1/s], "stderr_per_step": (k,) (from
    BATCHES batch means), "unstable": the count of exponents above 3 standard errors of 0,
    "state": the final state}. The count of unstable directions is what a shadowing estimator's cost grows
    with; 1 / the leading exponent is the horizon over which exact tangents stay useful.
    """
    from dem_jax.simulate import rollout

    tau = steps_per_collision * float(config.dt)
    length = float(jnp.mean(state.particles.radius))

    @jax.jit
    def block(s, tangents):
        def advance(z):
            out = rollout(_with_dynamic(s, z, tau, length), params, config, block_steps)[0]
            return _dynamic(out, tau, length), out

        _, lin, out = jax.linearize(advance, _dynamic(s, tau, length), has_aux=True)
        q, r = jnp.linalg.qr(jax.vmap(lin, in_axes=1, out_axes=1)(tangents))
        return out, q, jnp.log(jnp.abs(jnp.diag(r)))

    size = _dynamic(state, tau, length).shape[0]
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((size, directions)))
    tangents = jnp.asarray(q, state.particles.pos.dtype)
    logs = []
    for _ in range(blocks):
        state, tangents, growth = block(state, tangents)
        logs.append(np.asarray(growth))
    logs = np.array(logs)[1:] / block_steps  # (blocks - 1, k) per step; the first block aligns the vectors
    mean = logs.mean(0)
    # batch means: the growth of consecutive blocks is correlated (a bounded oscillation gives
    # alternating signs), so the error comes from the spread of a few batches of blocks
    batches = np.array_split(logs, min(BATCHES, len(logs)))
    per_batch = np.array([b.mean(0) for b in batches])
    se = per_batch.std(0, ddof=1) / np.sqrt(len(batches)) if len(batches) > 1 else np.full(directions, np.inf)
    return {"per_step": mean, "per_second": mean / float(config.dt), "stderr_per_step": se,
            "unstable": int(np.sum(mean > 3 * se)), "state": state}
