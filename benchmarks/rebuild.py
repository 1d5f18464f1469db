"""Cost of one neighbour rebuild and of its parts on the settled packings of benchmarks/packing.py.

Times (best of rounds, each the mean of 20 calls of the jitted function) the cell sort
(``cell_runs``), the particle-pair search (``build_neighbors``, the sort included), the particle-wall list
(``build_wall_list``), the spring carry-over (``carry_history``) and the whole ``rebuild``,
float32, on this machine's cores (``taskset -c 0 python ...`` for one core). Runs on an older
tree too (``PYTHONPATH=OLD python benchmarks/rebuild.py``; its sort is not timed alone there).

    python benchmarks/rebuild.py --n 4000 16000 [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)  # float64 available; the runs here are float32

import jax.numpy as jnp  # noqa: E402

from dem_jax import neighbors as nb  # noqa: E402

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import throughput  # noqa: E402


def best_ms(fn, args, rounds=5, calls=20) -> float:
    f = jax.jit(fn)
    jax.block_until_ready(f(*args))
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            out = f(*args)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[4000, 16000])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'N':>7} {'cell sort':>9} {'pairs':>7} {'walls':>7} {'springs':>7} {'rebuild':>7}   (ms, float32)")
    for n in args.n:
        state, _, cfg = throughput.setup(n, jnp.float32, 10)
        p, w, c = state.particles, state.walls, state.contacts
        sort = getattr(nb, "cell_runs", None)
        row = {"n": n,
               "cell sort": best_ms(lambda p: sort(p.pos, p.active, cfg), (p,)) if sort else float("nan"),
               "pairs": best_ms(lambda p: nb.build_neighbors(p, cfg), (p,)),
               "walls": best_ms(lambda p, w: nb.build_wall_list(p, w, cfg), (p, w)),
               "springs": best_ms(lambda c: nb.carry_history(c.nbr_idx, c.nbr_idx, c.nbr_xi, n), (c,)),
               "rebuild": best_ms(lambda p, w, c: nb.rebuild(p, w, c, cfg), (p, w, c))}
        rows.append(row)
        print(f"{n:>7} {row['cell sort']:>9.2f} {row['pairs']:>7.2f} {row['walls']:>7.2f} {row['springs']:>7.2f} "
              f"{row['rebuild']:>7.2f}", flush=True)
    if args.json:
        print(json.dumps({"benchmark": "rebuild", "device": str(jax.devices()[0]), "rows": rows}))


if __name__ == "__main__":
    main()
