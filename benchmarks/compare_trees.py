"""Throughput of two source trees side by side: a change against the commit before it.

Each round runs ``benchmarks/throughput.py`` of each tree once per case, alternating, with the
same interpreter (the tree's own ``dem_jax`` first on the path), so both share the machine's
load; the table gives each tree's best round and the ratio.

    git worktree add /tmp/base HEAD~3
    python benchmarks/compare_trees.py /tmp/base . --n 4000 16000 --rebuild-every 10 100
    python benchmarks/compare_trees.py /tmp/base . --dim 3 --n 4000 --rebuild-every 10 100
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys


def one(tree: pathlib.Path, n: int, ns: int, dtype: str, work: float, dim: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, str(tree / "benchmarks" / "throughput.py"), "--n", str(n), "--rebuild-every",
                          str(ns), "--dtype", dtype, "--particle-steps", str(work), "--dim", str(dim), "--json"],
                         env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])["rows"][0]["particle_steps_per_s"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", type=pathlib.Path)
    ap.add_argument("new", type=pathlib.Path)
    ap.add_argument("--n", type=int, nargs="+", default=[4000, 16000])
    ap.add_argument("--rebuild-every", type=int, nargs="+", default=[10, 100])
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--particle-steps", type=float, default=2e7)
    ap.add_argument("--dim", type=int, default=2, choices=(2, 3), help="3: the bed of spheres")
    args = ap.parse_args(argv)
    trees = {"base": args.base.resolve(), "new": args.new.resolve()}
    best = {}
    for r in range(args.rounds):
        for n in args.n:
            for ns in args.rebuild_every:
                for name, tree in (trees.items() if r % 2 == 0 else reversed(trees.items())):
                    v = one(tree, n, ns, args.dtype, args.particle_steps, args.dim)
                    best[name, n, ns] = max(best.get((name, n, ns), 0.0), v)
                    print(f"round {r} {name:>4} N={n} n_s={ns}: {v / 1e6:.2f} M particle-steps/s", flush=True)
    print(f"\n{'N':>7} {'n_s':>4} {'base':>8} {'new':>8} {'new/base':>8}   (M particle-steps/s, {args.dtype}, best of {args.rounds})")
    for n in args.n:
        for ns in args.rebuild_every:
            b, w = best["base", n, ns], best["new", n, ns]
            print(f"{n:>7} {ns:>4} {b / 1e6:>8.2f} {w / 1e6:>8.2f} {w / b:>8.3f}")


if __name__ == "__main__":
    main()
