"""Where a step's time goes: the settled bed of ``benchmarks/throughput.py`` (discs in a box of
segments, or with ``--dim 3`` spheres in a box of planes; float32), timed whole and by part:
the force path (particle pairs, wall pairs), the rest of the step (integration, bodies, checks)
and the neighbour rebuild, each jitted alone, milliseconds per call (best of the mean over
``--reps`` calls), with the slots' occupancy.

    python benchmarks/profile_step.py --n 16000
    python benchmarks/profile_step.py --dim 3 --n 4000
    taskset -c 0 python benchmarks/profile_step.py --n 16000     # one core
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import jax
import jax.numpy as jnp

import dem_jax as dj
from dem_jax import forces, forces3d, integrate, integrate3d, neighbors
from dem_jax.compile_options import jit_forward

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from throughput import setup, setup_3d  # noqa: E402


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


def in_loop(part, reps: int):
    """``part(state, params)`` called ``reps`` times in one scan (compiled as forward runs are), each call's positions, velocities and spins
    nudged by
    0 x the sum of all its outputs (so none is hoisted, dropped or computed in part): a part's
    cost inside a compiled loop, without a call's dispatch and copies."""

    def run(state, params):
        def body(s, _):
            used = sum(jnp.sum(x.astype(s.particles.pos.dtype)) for x in jax.tree_util.tree_leaves(part(s, params)))
            p = s.particles
            return s.replace(particles=p.replace(pos=p.pos + 0.0 * used, vel=p.vel + 0.0 * used,
                                                 omega=p.omega + 0.0 * used)), None

        return jax.lax.scan(body, state, None, length=reps)[0].particles.pos

    return jit_forward(run)


def occupancy(state, cfg) -> str:
    p, c = state.particles, state.contacts
    filled = float(jnp.mean(jnp.sum(c.nbr_idx < p.n, axis=1)))
    pairs = (f", P = {c.pair_i.shape[0]} pairs ({int(jnp.sum(c.pair_i < p.n))} filled)" if c.pair_i.shape[0]
             else f" ({int(jnp.sum(c.nbr_idx < p.n)) // 2} pairs)")
    return (f"N = {p.n}, K = {cfg.max_neighbors} slots ({filled:.1f} filled on average){pairs}, Mw = "
            f"{cfg.max_wall_contacts} wall slots ({int(jnp.sum(c.wall_pid < p.n))} filled), {state.walls.n} walls")


def force_parts(cfg, dim: int):
    """The force path's parts, each (state, params) -> its outputs (all of which the loop uses)."""
    path, dt = (forces if dim == 2 else forces3d), cfg.dt
    args = lambda s: (s.particles.pos, s.particles.vel, s.particles.omega, s.particles)  # noqa: E731
    if dim == 2:
        pairs = lambda s, q: forces.particle_pairs(*args(s), s.contacts.nbr_idx, s.contacts.nbr_xi, q, cfg, dt)  # noqa: E731
    else:
        pairs = lambda s, q: forces3d.particle_pairs(*args(s), s.contacts.pair_i, s.contacts.pair_j,  # noqa: E731
                                                     s.contacts.pair_xi, q, cfg, dt)
    return {
        "forces (pairs and walls)": lambda s, q: path.compute_forces(*args(s), s.walls, s.contacts, q, cfg, dt)[:2],
        "  particle pairs": pairs,
        "  wall pairs": lambda s, q: path.wall_pairs(*args(s), s.walls, s.contacts.wall_pid, s.contacts.wall_sid,
                                                     s.contacts.wall_xi, q, cfg, dt),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--n", type=int, default=None, help="particles (default 16 000 in 2-D, 4 000 in 3-D)")
    ap.add_argument("--reps", type=int, default=100, help="calls of each part in one compiled loop (a multiple "
                    "of 100: the rollout rebuilds every 100 steps)")
    args = ap.parse_args()
    if args.reps < 100 or args.reps % 100:
        ap.error(f"--reps must be a multiple of 100, got {args.reps}")
    n = args.n or (16000 if args.dim == 2 else 4000)
    state, params, cfg = (setup if args.dim == 2 else setup_3d)(n, jnp.float32, 100)
    print(occupancy(state, cfg))
    engine = integrate if args.dim == 2 else integrate3d
    run = jit_forward(lambda s, q: dj.rollout(s, q, cfg, args.reps)[0])
    steps = jit_forward(lambda s, q: jax.lax.scan(lambda x, _: (engine.step(x, q, cfg), None), s, None, args.reps)[0])
    timed = {
        f"rollout ({args.reps} steps, one rebuild), per step": run,
        "step (no skin check, no rebuild)": steps,
        **{name: in_loop(part, args.reps) for name, part in force_parts(cfg, args.dim).items()},
        "rebuild (neighbours, walls, history carried over)": in_loop(
            lambda s, q: neighbors.rebuild(s.particles, s.walls, s.contacts, cfg, s.bodies)[0].nbr_idx, args.reps),
    }
    print(f"milliseconds per call, in a compiled loop of {args.reps}:")
    for name, f in timed.items():
        print(f"{name:55s} {ms_per_call(f, state, params, reps=2) / args.reps:8.3f}")


if __name__ == "__main__":
    main()
