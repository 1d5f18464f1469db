"""Cost of gradients through whole runs.

For each N and horizon T: time of the forward run, time(jacfwd over 2 parameters) / time(forward),
time(one jvp, 1 parameter) / time(forward), time(grad, checkpointed reverse mode) / time(forward),
and the peak memory of each program (XLA's compiled memory analysis: arguments + outputs +
temporaries), float64. The programs are compiled first and then timed in interleaved rounds
(best of each), so that the ratios compare runs made side by side on a shared machine.

    python benchmarks/gradients.py                       # N = 1000, 4000; T = 1e3, 1e4, 1e5
    python benchmarks/gradients.py --n 1000 --steps 1000 10000 --json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import dem_jax as dj  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from packing import KN, settled_packing  # noqa: E402
from timing import best_of  # noqa: E402


def setup(n):
    packing, width, height = settled_packing(n)
    parts = dj.make_discs(packing["pos"], packing["radius"])
    walls = dj.box_walls((0.0, 0.0), (width, height + 1e-3))
    params = dj.make_params(kn=KN, mu=0.5, eps=0.5)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (width + 1e-3, height + 2e-3), skin=0.2e-3,
                         rebuild="fixed", rebuild_every=50, walls=walls)
    state = jax.jit(dj.init_state, static_argnums=3)(parts, walls, params, cfg)
    # the floor slides at 1 cm/s: a sheared bed
    state = state.replace(walls=state.walls.replace(vel=state.walls.vel.at[0, 0].set(0.01)))
    return state, params, cfg


def peak(compiled):
    m = compiled.memory_analysis()
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes) if m else None


def bench(n, steps, rounds=3):
    state, params, cfg = setup(n)

    def outcome(theta):
        mu, eps = theta
        p = params.replace(mu=jnp.full((1, 1), mu), eps=jnp.full((1, 1), eps))
        _, rec = dj.rollout(state, p, cfg, steps, observe=lambda s, q: s.wall_force[3, 1], record_every=50, checkpoint=True)
        return jnp.mean(rec)

    theta = jnp.array([0.5, 0.5])
    row = {"n": n, "steps": steps}
    programs = [("forward", outcome), ("jacfwd", jax.jacfwd(outcome)),
                ("jvp", lambda t: jax.jvp(outcome, (t,), (jnp.array([1.0, 0.0]),))[1]), ("grad", jax.grad(outcome))]
    compiled = {}
    for name, fn in programs:
        t0 = time.perf_counter()
        compiled[name] = jax.jit(fn).lower(theta).compile()
        row[f"{name}_compile_s"] = round(time.perf_counter() - t0, 2)
        row[f"{name}_peak_bytes"] = peak(compiled[name])
    long_run = n * steps >= 1e8  # minutes a program: one timed call each, no warm-up
    if not long_run:
        for c in compiled.values():
            jax.block_until_ready(c(theta))
    best = best_of(compiled, (theta,), rounds if not long_run else 1)
    for name in compiled:
        row[f"{name}_s"] = best[name]
    for name in ("jacfwd", "jvp", "grad"):
        row[f"{name}_over_forward"] = best[name] / best["forward"]
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--steps", type=int, nargs="+", default=[1000, 10_000, 100_000])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'N':>6} {'T':>7} {'fwd s':>8} {'jacfwd/fwd':>10} {'jvp/fwd':>8} {'grad/fwd':>9} {'fwd MB':>8} {'jacfwd MB':>9} {'grad MB':>8}")
    for n in args.n:
        for t in args.steps:
            r = bench(n, t)
            rows.append(r)
            mb = lambda k: r[k] / 1e6 if r[k] else float("nan")
            print(f"{n:>6} {t:>7} {r['forward_s']:>8.3f} {r['jacfwd_over_forward']:>10.2f} {r['jvp_over_forward']:>8.2f} {r['grad_over_forward']:>9.2f} "
                  f"{mb('forward_peak_bytes'):>8.1f} {mb('jacfwd_peak_bytes'):>9.1f} {mb('grad_peak_bytes'):>8.1f}", flush=True)
    if args.json:
        print(json.dumps({"benchmark": "gradients", "device": str(jax.devices()[0]), "rows": rows}))


if __name__ == "__main__":
    main()
