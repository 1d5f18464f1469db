"""Where a 3-D step's time goes: the settled bed of spheres of ``benchmarks/throughput.py
--dim 3`` (float32, a box of planes), timed whole and by part: the force path (particle pairs,
wall pairs) and the neighbour rebuild, each jitted alone, milliseconds per call (best of the
mean over ``--reps`` calls), with the slots' occupancy.

    python benchmarks/profile_3d.py --n 4000
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import jax
import jax.numpy as jnp

import dem_jax as dj
from dem_jax import forces3d, neighbors
from dem_jax.compile_options import jit_forward

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from throughput import setup_3d  # noqa: E402


def ms_per_call(f, *args, reps: int = 20) -> float:
    jax.block_until_ready(f(*args))
    best = float("inf")
    for _ in range(2):
        t0 = time.perf_counter()
        for _ in range(reps):
            out = f(*args)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / reps * 1e3)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--reps", type=int, default=20)
    args = ap.parse_args()
    state, params, cfg = setup_3d(args.n, jnp.float32, 100)
    p, c, dt = state.particles, state.contacts, cfg.dt
    filled = float(jnp.mean(jnp.sum(c.nbr_idx < p.n, axis=1)))
    print(f"N = {p.n}, K = {cfg.max_neighbors} slots ({filled:.1f} filled on average), P = {c.pair_i.shape[0]} "
          f"pairs ({int(jnp.sum(c.pair_i < p.n))} filled), Mw = {cfg.max_wall_contacts} "
          f"wall slots ({int(jnp.sum(c.wall_pid < p.n))} filled), {state.walls.n} planes")
    run = jit_forward(lambda s, q: dj.rollout(s, q, cfg, 100)[0])
    parts = {
        "step (100 steps, one rebuild), per step": lambda: ms_per_call(run, state, params, reps=2) / 100,
        "forces (pairs and walls)": lambda: ms_per_call(jax.jit(lambda s, q: forces3d.compute_forces(
            s.particles.pos, s.particles.vel, s.particles.omega, s.particles, s.walls, s.contacts, q, cfg, dt)[:2]),
            state, params, reps=args.reps),
        "particle pairs": lambda: ms_per_call(jax.jit(lambda s, q: forces3d.particle_pairs(
            s.particles.pos, s.particles.vel, s.particles.omega, s.particles, s.contacts.pair_i, s.contacts.pair_j,
            s.contacts.pair_xi, q, cfg, dt).fx), state, params, reps=args.reps),
        "wall pairs": lambda: ms_per_call(jax.jit(lambda s, q: forces3d.wall_pairs(
            s.particles.pos, s.particles.vel, s.particles.omega, s.particles, s.walls, s.contacts.wall_pid,
            s.contacts.wall_sid, s.contacts.wall_xi, q, cfg, dt).fx), state, params, reps=args.reps),
        "rebuild (neighbours, walls, history carried over)": lambda: ms_per_call(jax.jit(
            lambda s: neighbors.rebuild(s.particles, s.walls, s.contacts, cfg, s.bodies)[0].nbr_idx), state,
            reps=args.reps),
    }
    for name, timed in parts.items():
        print(f"{name:55s} {timed():8.3f} ms")


if __name__ == "__main__":
    main()
