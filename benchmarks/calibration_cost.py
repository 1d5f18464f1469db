"""Cost of one evaluation of the main job's calibration model (the shear tester), with the
members on one CPU device and sharded over one device per core.

Builds the ensemble that ``dem-jax calibrate shear-tester`` fits (JobSettings' defaults: 6
members, the default tester, the shipped reference's loads) and times its two programmes as
the job compiles them (``dem_jax.compile_options``): ``predict`` (nu of every member) and
``jacobian`` (jacfwd of it over the fitted parameters, finite gradient memory). Each device
count runs in its own process (the count is fixed when JAX starts; ``use_cpu_cores``); the
processes take turns for ``--repeat`` rounds and the best of each counts. Prints seconds,
particle-steps per second of ``predict`` and the speed-up; ``--json`` adds a JSON line.
Float32, as the job runs (``--float64`` for double precision).

    python benchmarks/calibration_cost.py                 # fit mu (the main job), ~4 min
    python benchmarks/calibration_cost.py --one-core      # also one device pinned to one core
    python benchmarks/calibration_cost.py --fit mu eps --devices 1 2 --repeat 2
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

START = {"mu": 0.7, "mu_wall": 0.7, "eps": 0.5, "eps_wall": 0.5, "kn": 1e6}


def one_count(args) -> dict:
    """Time predict and jacobian in this process, on ``args.one`` CPU devices."""
    from dem_jax.ensemble import use_cpu_cores

    use_cpu_cores(args.one)
    import jax
    import jax.numpy as jnp
    import numpy as np
    from timing import best_of

    from calibration.job import JobSettings, _keys
    from calibration.reference import SEED_REFERENCE, load_reference
    from calibration.shear import SHEAR_TESTER, ShearModel
    from calibration.transforms import ParameterSpace

    jax.config.update("jax_enable_x64", args.float64)
    settings = JobSettings()
    tester = SHEAR_TESTER.with_reference(settings.protocol, load_reference(SEED_REFERENCE))
    space = ParameterSpace.of(tuple(args.fit))
    fixed = {"eps": tester.eps} if "eps" not in space.names else {}
    t0 = time.perf_counter()
    model = ShearModel(tester, _keys(settings.seed, settings.members), space, fixed=fixed)
    row = {"devices": len(jax.devices()), "prepare s": round(time.perf_counter() - t0, 1)}
    u = jnp.asarray(space.to_unconstrained({n: START[n] for n in args.fit}))
    compiled = {}
    for name, fn in (("predict", model._predict), ("jacobian", model._jacobian)):
        t0 = time.perf_counter()
        compiled[name] = fn.lower(model.states, u).compile()
        row[f"{name} compile s"] = round(time.perf_counter() - t0, 1)
    for name, c in compiled.items():  # warm-up; a failed run would time nothing useful
        diag = c(model.states, u)[1] if name == "predict" else c(model.states, u)[1][1]
        if int(np.bitwise_or.reduce(np.asarray(diag.flags).ravel())):
            raise SystemExit(f"{name}: the runs set error flags {diag.flags}; the job would adapt its config")
    best = best_of(compiled, (model.states, u), args.rounds)
    row.update({f"{name} s": round(v, 3) for name, v in best.items()})
    row["work"] = settings.members * tester.n_particles * tester.n_steps
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fit", nargs="+", default=["mu"], choices=sorted(START))
    ap.add_argument("--devices", type=int, nargs="+", default=[1, len(os.sched_getaffinity(0))],
                    help="CPU device counts to compare (default: 1 and one per core)")
    ap.add_argument("--one-core", action="store_true",
                    help="first a baseline of one device pinned to core 0 (taskset -c 0), row '1 core'")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of processes, alternating the order")
    ap.add_argument("--rounds", type=int, default=2, help="timed calls of each programme in a process")
    ap.add_argument("--float64", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: time one device count
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one_count(args)))
        return
    best = {}
    forwarded = ["--fit", *args.fit, "--rounds", str(args.rounds)] + (["--float64"] if args.float64 else [])
    runs = {str(d): (d, []) for d in args.devices}
    if args.one_core:
        runs = {"1 core": (1, ["taskset", "-c", "0"]), **runs}
    for r in range(args.repeat):
        for label in (list(runs) if r % 2 == 0 else list(runs)[::-1]):
            d, pin = runs[label]
            out = subprocess.run([*pin, sys.executable, __file__, "--one", str(d), *forwarded], capture_output=True, text=True)
            if out.returncode:
                raise SystemExit(f"{label}: {out.stderr[-2000:]}")
            row = json.loads(out.stdout.strip().splitlines()[-1])
            row["label"] = label
            old = best.get(label)
            best[label] = row if old is None else {k: min(v, old[k]) if k.endswith(" s") else v for k, v in row.items()}
    base = best[next(iter(runs))]
    print(f"6 members of the default tester, fit {args.fit}, {'float64' if args.float64 else 'float32'}; "
          f"{len(os.sched_getaffinity(0))} cores")
    print(f"{'devices':>7} {'prepare s':>9} {'predict s':>10} {'M p-steps/s':>12} {'jacobian s':>11} {'speed-up':>9}")
    for label, row in best.items():
        print(f"{label:>7} {row['prepare s']:>9.1f} {row['predict s']:>10.2f} {row['work'] / row['predict s'] / 1e6:>12.2f} "
              f"{row['jacobian s']:>11.2f} {base['predict s'] / row['predict s']:>5.2f} / {base['jacobian s'] / row['jacobian s']:.2f}")
    if args.json:
        print(json.dumps({"benchmark": "calibration_cost", "fit": args.fit, "float64": args.float64, "rows": list(best.values())}))


if __name__ == "__main__":
    main()
