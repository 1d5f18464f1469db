"""What two forward-mode tangent directions cost, arranged two ways.

The sheared bed and outcome of ``benchmarks/gradients.py`` (mean shear load on a wall, float64,
rebuild every 50 steps), d outcome / d (mu, eps) by
  jacfwd      ``jax.jacfwd`` of the run: vmap of a jvp, the two tangents batched (2, ...);
  sequential  one primal step shared by both tangents: ``jax.linearize`` of every step and
              every rebuild, its linear map applied to each tangent in turn (unbatched),
each compiled with XLA's defaults and with the forward options (``dem_jax.compile_options``),
against the forward run compiled both ways. Interleaved rounds, best of each; prints seconds and
ratios to both forward runs, and checks that the arrangements agree.

    python benchmarks/tangent_cost.py                 # N = 4000, T = 1000: ~2 min on 2 cores
    python benchmarks/tangent_cost.py --n 1000 --steps 2000 --json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import dem_jax as dj  # noqa: E402
from dem_jax.compile_options import forward_options  # noqa: E402
from dem_jax.integrate import step as verlet_step  # noqa: E402
from dem_jax.simulate import rebuild_state  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from gradients import setup  # noqa: E402
from timing import best_of  # noqa: E402


def programmes(state, params, cfg, steps):
    """{name: theta -> value} for the forward run and the two arrangements of its jacobian."""
    ns = cfg.rebuild_every
    leaves, treedef = jax.tree_util.tree_flatten(state)
    # what no step changes carries no tangent (as rollout reads it from its closure): the
    # discs' radius, mass, inertia and the walls (their motion is their velocity)
    p = state.particles
    constant = {id(x) for x in [p.radius, p.mass, p.inertia, *jax.tree_util.tree_leaves(state.walls)]}
    inexact = [jnp.issubdtype(x.dtype, jnp.inexact) and id(x) not in constant for x in leaves]
    wall_force_leaf = sum(inexact[:next(i for i, x in enumerate(leaves) if x is state.wall_force)])

    def split(s):  # (leaves with a tangent, the rest)
        ls = jax.tree_util.tree_leaves(s)
        return [x for x, f in zip(ls, inexact) if f], [x for x, f in zip(ls, inexact) if not f]

    def merge(fl, il):
        fi, ii = iter(fl), iter(il)
        return jax.tree_util.tree_unflatten(treedef, [next(fi) if f else next(ii) for f in inexact])

    def contact_params(theta):
        return params.replace(mu=jnp.full((1, 1), theta[0]), eps=jnp.full((1, 1), theta[1]))

    def forward(theta):
        _, rec = dj.rollout(state, contact_params(theta), cfg, steps, observe=lambda s, q: s.wall_force[3, 1],
                            record_every=ns)
        return jnp.mean(rec)

    def shared_primal(fun, s, theta, tangents, directions):
        """fun(s, theta) -> s' and its jvp along each (state tangent, parameter direction)."""
        fl, il = split(s)

        def f(x, th):
            return split(fun(merge(x, il), th))

        out, linear, rest = jax.linearize(f, fl, theta, has_aux=True)
        return merge(out, rest), [linear(t, d) for t, d in zip(tangents, directions)]

    def sequential(theta):
        directions = list(jnp.eye(theta.shape[0], dtype=theta.dtype))
        tangents = [[jnp.zeros_like(x) for x in split(state)[0]] for _ in directions]

        def one_step(carry, _):
            s, ts = carry
            return shared_primal(lambda s_, th: verlet_step(s_, contact_params(th), cfg), s, theta, ts, directions), None

        def block(carry, _):
            s, ts = carry
            s, ts = shared_primal(lambda s_, th: rebuild_state(s_, cfg), s, theta, ts, directions)
            (s, ts), _ = jax.lax.scan(one_step, (s, ts), None, length=ns)
            return (s, ts), jnp.stack([t[wall_force_leaf][3, 1] for t in ts])

        _, records = jax.lax.scan(block, (state, tangents), None, length=steps // ns)
        return jnp.mean(records, axis=0)

    return {"forward": forward, "jacfwd": jax.jacfwd(forward), "sequential": sequential}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    state, params, cfg = setup(args.n)
    if args.steps % cfg.rebuild_every:
        raise SystemExit(f"--steps must be a multiple of the bed's rebuild_every={cfg.rebuild_every}")
    theta = jnp.array([0.5, 0.5])
    compiled = {}
    for name, fn in programmes(state, params, cfg, args.steps).items():
        for label, opts in (("defaults", {}), ("options", forward_options())):
            compiled[name, label] = jax.jit(fn, compiler_options=opts).lower(theta).compile()
    values = {k: jax.block_until_ready(c(theta)) for k, c in compiled.items()}
    ref = values["jacfwd", "defaults"]
    worst = max(float(jnp.max(jnp.abs(v - ref)) / jnp.max(jnp.abs(ref))) for k, v in values.items() if k[0] != "forward")
    best = best_of(compiled, (theta,), args.rounds)
    f_def, f_opt = best["forward", "defaults"], best["forward", "options"]
    print(f"N = {args.n}, T = {args.steps}, float64, {jax.devices()[0]}; the jacobians agree to {worst:.1e} (relative)")
    print(f"{'programme':>12} {'options':>9} {'s':>8} {'/ fwd defaults':>15} {'/ fwd options':>14}")
    for (name, label), t in best.items():
        print(f"{name:>12} {label:>9} {t:>8.3f} {t / f_def:>15.2f} {t / f_opt:>14.2f}")
    if args.json:
        rows = [{"programme": n, "options": lab, "s": t} for (n, lab), t in best.items()]
        print(json.dumps({"benchmark": "tangent_cost", "device": str(jax.devices()[0]), "n": args.n, "steps": args.steps,
                          "relative_disagreement": worst, "rows": rows}))


if __name__ == "__main__":
    main()
