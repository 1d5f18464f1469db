"""Ensemble throughput: M members of N particles in one vmapped program,
against one run of M x N particles and against the M members run one after another.

Each member is the same settled bed (the cached N-disc packing of benchmarks/packing.py) with
its own small random velocities, in its own box; the big run tiles M copies of it side by side
in one box. All float32, rebuild="fixed" every 10 steps, same steps. Prints particle-steps per
second of each and the ratios (measured side by side in one process: the three runs take turns
in each of --repeat rounds and the best time of each counts).

    python benchmarks/ensemble.py                  # M = 46, N = 1000
    python benchmarks/ensemble.py --members 8 --n 1000 --steps 500
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import dem_jax as dj
from dem_jax import ensemble

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from packing import D_MAX, KN, settled_packing  # noqa: E402


def interleaved(runs: dict, repeat: int):
    """Best wall time of each {name: (fn, arg)} over ``repeat`` rounds, the runs taking turns in
    every round (so that a slow spell of a shared machine hits them alike); compiled and warmed
    up first. Returns ({name: best s}, {name: all s}, {name: output})."""
    outs = {k: jax.block_until_ready(fn(x)) for k, (fn, x) in runs.items()}
    times = {k: [] for k in runs}
    for _ in range(repeat):
        for k, (fn, x) in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(x))
            times[k].append(time.perf_counter() - t0)
    return {k: min(v) for k, v in times.items()}, times, outs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=46)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3, help="timed rounds (best of each is reported)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    m, steps = args.members, args.steps
    packing, width, height = settled_packing(args.n)
    params = dj.make_params(kn=KN, mu=0.5, eps=0.5, dtype=jnp.float32)
    top = height + D_MAX

    def scene(copies):
        pos = np.concatenate([packing["pos"] + [i * width, 0.0] for i in range(copies)])
        parts = dj.make_discs(pos, np.tile(packing["radius"], copies), dtype=jnp.float32)
        rng = np.random.default_rng(copies)
        parts = parts.replace(vel=jnp.asarray(1e-3 * rng.standard_normal((len(pos), 2)), jnp.float32))
        walls = dj.box_walls((0.0, 0.0), (copies * width, top), dtype=jnp.float32)
        cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (copies * width + 1e-3, top + 1e-3),
                             walls=walls, rebuild="fixed", rebuild_every=10, max_neighbors=8)
        return parts, walls, cfg

    parts, walls, cfg = scene(1)
    singles = []
    for k in range(m):
        rng = np.random.default_rng(100 + k)
        p = parts.replace(vel=jnp.asarray(1e-3 * rng.standard_normal(parts.vel.shape), jnp.float32))
        singles.append(dj.init_state(p, walls, params, cfg))
    batch, cfg_b = ensemble.stack(singles, cfg)
    run_batch = jax.jit(jax.vmap(lambda s: dj.rollout(s, params, cfg_b, steps)[0]))
    run_one = jax.jit(lambda s: dj.rollout(s, params, cfg_b, steps)[0])
    s0 = dj.resize(singles[0], cfg_b)
    big, big_walls, big_cfg = scene(m)
    big_state = dj.init_state(big, big_walls, params, big_cfg)
    run_big = jax.jit(lambda s: dj.rollout(s, params, big_cfg, steps)[0])
    best, every, outs = interleaved({"batch": (run_batch, batch), "one": (run_one, s0), "big": (run_big, big_state)},
                                    args.repeat)
    assert not np.any(np.asarray(outs["batch"].diag.flags)), "ensemble run set error flags"
    assert not int(outs["big"].diag.flags), "big run set error flags"
    t_batch, t_one, t_big = best["batch"], best["one"], best["big"]
    t_seq = t_one * m  # M members one after another (same compiled program, no recompiles)

    work = m * args.n * steps
    rows = {"ensemble (vmap)": work / t_batch, f"one run of {m * args.n}": work / t_big,
            "members one after another": work / t_seq}
    print(f"M = {m} members x N = {args.n} discs, {steps} steps, float32, rebuild every 10; {jax.devices()[0].platform}")
    for k, v in rows.items():
        print(f"  {k:28s} {v / 1e6:8.2f} M particle-steps/s")
    print(f"  throughput ratios: ensemble / one big run = {t_big / t_batch:.2f}, ensemble / sequential = {t_seq / t_batch:.2f}")
    spread = {k: f"{min(v):.2f}-{max(v):.2f} s" for k, v in every.items()}
    print(f"  wall time per round (best-worst of {args.repeat}): ensemble {spread['batch']}, big run {spread['big']}, "
          f"one member {spread['one']}")
    if args.json:
        print(json.dumps({"members": m, "n": args.n, "steps": steps, "particle_steps_per_s": rows,
                          "ratio_vs_big": t_big / t_batch, "ratio_vs_sequential": t_seq / t_batch, "round_times_s": every}))


if __name__ == "__main__":
    main()
