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


def parts_2d(cfg):
    """The 2-D force path's parts, each (state, params) -> its outputs."""
    dt = cfg.dt
    args = lambda s: (s.particles.pos, s.particles.vel, s.particles.omega, s.particles)  # noqa: E731
    c = lambda s: s.contacts  # noqa: E731
    return {
        "forces (pairs and walls)": lambda s, q: forces.compute_forces(*args(s), s.walls, c(s), q, cfg, dt)[:2],
        "  particle pairs": lambda s, q: forces.particle_contact_forces(*args(s), c(s).nbr_idx, c(s).nbr_xi, q, cfg,
                                                                        dt)[:3],
        "  wall pairs": lambda s, q: forces.wall_contact_forces(*args(s), s.walls, c(s).wall_pid, c(s).wall_sid,
                                                                c(s).wall_xi, q, cfg, dt)[:3],
    }


def parts_3d(cfg):
    """The 3-D force path's parts, each (state, params) -> its outputs."""
    dt = cfg.dt
    args = lambda s: (s.particles.pos, s.particles.vel, s.particles.omega, s.particles)  # noqa: E731
    c = lambda s: s.contacts  # noqa: E731
    return {
        "forces (pairs and walls)": lambda s, q: forces3d.compute_forces(*args(s), s.walls, c(s), q, cfg, dt)[:2],
        "  particle pairs": lambda s, q: forces3d.particle_pairs(*args(s), c(s).pair_i, c(s).pair_j, c(s).pair_xi,
                                                                 q, cfg, dt).fx,
        "  wall pairs": lambda s, q: forces3d.wall_pairs(*args(s), s.walls, c(s).wall_pid, c(s).wall_sid,
                                                         c(s).wall_xi, q, cfg, dt).fx,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--n", type=int, default=None, help="particles (default 16 000 in 2-D, 4 000 in 3-D)")
    ap.add_argument("--reps", type=int, default=100, help="calls of each part in one compiled loop")
    args = ap.parse_args()
    n = args.n or (16000 if args.dim == 2 else 4000)
    state, params, cfg = (setup if args.dim == 2 else setup_3d)(n, jnp.float32, 100)
    print(occupancy(state, cfg))
    engine = integrate if args.dim == 2 else integrate3d
    run = jit_forward(lambda s, q: dj.rollout(s, q, cfg, args.reps)[0])
    steps = jit_forward(lambda s, q: jax.lax.scan(lambda x, _: (engine.step(x, q, cfg), None), s, None, args.reps)[0])
    timed = {
        f"rollout ({args.reps} steps, one rebuild), per step": run,
        "step (no skin check, no rebuild)": steps,
        **{name: in_loop(part, args.reps) for name, part in (parts_2d if args.dim == 2 else parts_3d)(cfg).items()},
        "rebuild (neighbours, walls, history carried over)": in_loop(
            lambda s, q: neighbors.rebuild(s.particles, s.walls, s.contacts, cfg, s.bodies)[0].nbr_idx, args.reps),
    }
    print(f"milliseconds per call, in a compiled loop of {args.reps}:")
    for name, f in timed.items():
        print(f"{name:55s} {ms_per_call(f, state, params, reps=2) / args.reps:8.3f}")


if __name__ == "__main__":
    main()
