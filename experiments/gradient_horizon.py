"""How far can we trust gradients of a chaotic granular run?

A settled bed of discs in a box whose floor slides at constant speed; the outcome is the
time-averaged shear force on the left wall over a horizon of T steps, as a function of the
particle friction mu. For each T the study compares

  (a) AD: d/dmu of one member's outcome (jax.grad, checkpointed reverse mode);
  (b) FD: central finite differences of that same member (two step sizes);
  (c) FD of the ensemble mean over M members (vmap), step h_ens: the reference, with its
      standard error from the members' paired differences;
  (d) the ensemble mean of the members' AD derivatives;
  (e) windowed AD: the run split into windows of W steps, each window differentiated with its
      start state held fixed (stop_gradient), averaged over windows and members.

Members share the packing and differ by independent random initial velocities of ~1 mm/s
(chaos decorrelates them). Writes results/gradient_horizon.{json,png} and prints the table.

    python experiments/gradient_horizon.py            # N = 256, M = 16, T up to 10^4 (minutes)
    SMOKE_TEST=1 python experiments/gradient_horizon.py
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import dem_jax as dj  # noqa: E402

SMOKE = bool(os.environ.get("SMOKE_TEST"))


def settled_bed(n, seed=0):
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(seed), n, (0.0, 0.0), 0.02, 0.8e-3, 1.2e-3, gap=0.0)
    height = float(np.max(parts.pos[:, 1])) + 2e-3
    walls = dj.box_walls((0.0, 0.0), (0.02, height))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.021, height + 1e-3), skin=0.3e-3, walls=walls)
    state = dj.run(parts, params, cfg, 8000, walls=walls).state
    p = state.particles
    state = state.replace(particles=p.replace(vel=0 * p.vel, omega=0 * p.omega))
    # the study runs batched: fixed rebuild schedule (a cond under vmap rebuilds every step)
    cfg = cfg.replace(rebuild="fixed", rebuild_every=10)
    return state, params, cfg


def members(state, m, key):
    v = 1e-3 * jax.random.normal(key, (m,) + state.particles.vel.shape, dtype=state.particles.vel.dtype)
    v = jnp.where(state.particles.active[None, :, None], v, 0.0)
    floor_speed = 0.01
    walls = state.walls.replace(vel=state.walls.vel.at[0, 0].set(floor_speed))
    base = state.replace(walls=walls)
    return jax.vmap(lambda vi: base.replace(particles=base.particles.replace(vel=vi)))(v)


def make_outcome(params, cfg, steps, record_every=10):
    def outcome(mu, state):
        p = params.replace(mu=jnp.full((1, 1), mu))
        _, rec = dj.rollout(state, p, cfg, steps, observe=lambda s, q: s.wall_force[3, 1], record_every=record_every, checkpoint=True)
        return jnp.mean(rec)

    return outcome


def windowed(params, cfg, steps, window):
    """d/dmu of the T-step mean with every window's start state held fixed."""
    n_win = steps // window
    inner = make_outcome(params, cfg, window)

    def starts(mu, state):
        p = params.replace(mu=jnp.full((1, 1), mu))

        def body(s, _):
            s2, _ = dj.rollout(s, p, cfg, window)
            return s2, s

        return jax.lax.scan(body, state, None, length=n_win)[1]

    def estimate(mu, state):
        s0 = jax.lax.stop_gradient(starts(mu, state))
        return jnp.mean(jax.vmap(jax.grad(inner), in_axes=(None, 0))(mu, s0))

    return estimate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=64 if SMOKE else 256)
    ap.add_argument("--members", type=int, default=4 if SMOKE else 16)
    ap.add_argument("--steps", type=int, nargs="+", default=[200, 400] if SMOKE else [250, 1000, 3000, 10000])
    ap.add_argument("--window", type=int, default=100 if SMOKE else 250)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--h", type=float, nargs="+", default=[1e-4, 1e-6])
    ap.add_argument("--h-ensemble", type=float, default=0.05)
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    state, params, cfg = settled_bed(args.n)
    ens = members(state, args.members, jax.random.PRNGKey(1))
    one = jax.tree_util.tree_map(lambda a: a[0], ens)
    mu = jnp.asarray(args.mu)
    rows = []
    print(f"N={args.n}, M={args.members}, window={args.window} steps, dt={cfg.dt:.3g} s")
    print(f"{'T':>6} {'AD one':>11} " + " ".join(f"{'FD one h=' + format(h, 'g'):>14}" for h in args.h)
          + f" {'FD ens (ref)':>12} {'+-SEM':>8} {'mean AD':>11} {'+-SEM':>8} {'windowed':>11} {'+-SEM':>8} {'s':>6}")
    for steps in args.steps:
        t0 = time.perf_counter()
        f = make_outcome(params, cfg, steps)
        f_one = jax.jit(f)
        f_each = jax.jit(lambda m: jax.vmap(f, in_axes=(None, 0))(m, ens))
        ad_one = float(jax.jit(jax.grad(f))(mu, one))
        fd_one = [float((f_one(mu + h, one) - f_one(mu - h, one)) / (2 * h)) for h in args.h]
        he = args.h_ensemble
        fd_each = np.asarray((f_each(mu + he) - f_each(mu - he)) / (2 * he))  # paired: same members at mu +- h
        fd_ens, fd_ens_sem = float(fd_each.mean()), float(fd_each.std(ddof=1) / np.sqrt(len(fd_each)))
        ad_each = np.asarray(jax.jit(jax.vmap(jax.grad(f), in_axes=(None, 0)))(mu, ens))
        win = windowed(params, cfg, steps, min(args.window, steps))
        win_each = np.asarray(jax.jit(jax.vmap(win, in_axes=(None, 0)))(mu, ens))
        row = {"steps": steps, "time_s": steps * cfg.dt, "ad_one": ad_one, "fd_one": dict(zip(map(str, args.h), fd_one)),
               "fd_ensemble": fd_ens, "fd_ensemble_sem": fd_ens_sem, "ad_mean": float(ad_each.mean()), "ad_sem": float(ad_each.std(ddof=1) / np.sqrt(len(ad_each))),
               "windowed_mean": float(win_each.mean()), "windowed_sem": float(win_each.std(ddof=1) / np.sqrt(len(win_each))),
               "wall_s": time.perf_counter() - t0}
        rows.append(row)
        print(f"{steps:>6} {ad_one:>11.4g} " + " ".join(f"{v:>14.4g}" for v in fd_one)
              + f" {fd_ens:>12.4g} {fd_ens_sem:>8.2g} {row['ad_mean']:>11.4g} {row['ad_sem']:>8.2g} {row['windowed_mean']:>11.4g}"
              f" {row['windowed_sem']:>8.2g} {row['wall_s']:>6.0f}", flush=True)

    meta = {"n": args.n, "members": args.members, "window": args.window, "mu": args.mu, "dt": cfg.dt,
            "h": args.h, "h_ensemble": args.h_ensemble, "outcome": "mean shear force on the left wall [N/m]"}
    tmp = out / "gradient_horizon.json.tmp"
    tmp.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    os.replace(tmp, out / "gradient_horizon.json")
    plot(rows, out / "gradient_horizon.png")
    print(f"wrote {out / 'gradient_horizon.json'} and {out / 'gradient_horizon.png'}")


def plot(rows, path):
    from dem_jax import plot as figures

    t = [r["steps"] for r in rows]
    curves = {"|AD| one trajectory": ([abs(r["ad_one"]) for r in rows], None, "o-")}
    for h in rows[0]["fd_one"]:
        curves[f"|FD| one trajectory, h={h}"] = ([abs(r["fd_one"][h]) for r in rows], None, "x--")
    curves["|mean AD| over members"] = ([abs(r["ad_mean"]) for r in rows], [r["ad_sem"] for r in rows], "s-")
    curves["|windowed AD|"] = ([abs(r["windowed_mean"]) for r in rows], [r["windowed_sem"] for r in rows], "d-")
    curves["|FD of ensemble mean| (reference)"] = ([abs(r["fd_ensemble"]) for r in rows],
                                                   [r["fd_ensemble_sem"] for r in rows], "k^-")
    fig = figures.plot_curves(t, curves, xlabel="horizon T [steps]", ylabel="|d(mean shear force)/d mu| [N/m]",
                              logx=True, logy=True)
    figures.save(fig, path)


if __name__ == "__main__":
    main()
