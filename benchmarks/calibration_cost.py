"""Cost of one evaluation of the main job's calibration model (the shear tester).

Builds the ensemble that ``dem-jax calibrate shear-tester`` fits (JobSettings' defaults: 6
members, the default tester, the shipped reference's loads) and times its two programmes,
each compiled with XLA's defaults and with the engine's forward options
(``dem_jax.compile_options``): ``predict`` (nu of every member) and ``jacobian`` (jacfwd of it
over the fitted parameters, finite gradient memory), in interleaved rounds (best of each), so
that the ratios compare runs made side by side. Prints seconds, particle-steps per second of
``predict`` and the ratios; ``--json`` adds a JSON line. Float32, as the job runs
(``--float64`` for double precision).

    python benchmarks/calibration_cost.py                 # fit mu (the main job), ~5 min
    python benchmarks/calibration_cost.py --fit mu eps --rounds 2
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
from timing import best_of

from calibration.job import JobSettings, _keys, _stage_loads
from calibration.reference import SEED_REFERENCE, load_reference
from calibration.shear import ShearModel, _value_and_aux
from calibration.transforms import ParameterSpace
from dem_jax.compile_options import forward_options

START = {"mu": 0.7, "mu_wall": 0.7, "eps": 0.5, "eps_wall": 0.5, "kn": 1e6}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fit", nargs="+", default=["mu"], choices=sorted(START))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--float64", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", args.float64)
    settings = JobSettings()
    tester = _stage_loads(settings.tester, load_reference(SEED_REFERENCE))
    space = ParameterSpace.of(tuple(args.fit))
    fixed = {"eps": tester.eps} if "eps" not in space.names else {}
    model = ShearModel(tester, _keys(settings.seed, settings.members), space, fixed=fixed)
    u = jnp.asarray(space.to_unconstrained({n: START[n] for n in args.fit}))
    value = lambda v: _value_and_aux(model._members(v))
    options = {"defaults": {}, "forward options": forward_options()}
    compiled, row = {}, {"members": settings.members, "particles": tester.n_particles, "steps": tester.n_steps,
                         "fit": args.fit, "float64": args.float64, "options": forward_options()}
    for label, opts in options.items():
        for name, fn in (("predict", model._members), ("jacobian", jax.jacfwd(value, has_aux=True))):
            t0 = time.perf_counter()
            compiled[name, label] = jax.jit(fn, compiler_options=opts).lower(u).compile()
            row[f"{name} compile s ({label})"] = round(time.perf_counter() - t0, 1)
    for (name, label), c in compiled.items():  # warm-up; a failed run would time nothing useful
        diag = c(u)[1] if name == "predict" else c(u)[1][1]
        if int(jnp.bitwise_or.reduce(diag.flags.ravel())):
            raise SystemExit(f"{name} ({label}): the runs set error flags {diag.flags}; the job would adapt its config")
    best = best_of(compiled, (u,), args.rounds)
    work = settings.members * tester.n_particles * tester.n_steps
    print(f"{settings.members} members x {tester.n_particles} discs x {tester.n_steps} steps, fit {args.fit}, {'float64' if args.float64 else 'float32'}")
    print(f"{'options':>16} {'predict s':>10} {'M p-steps/s':>12} {'jacobian s':>11} {'jac/predict':>12}")
    for label in options:
        p, j = best["predict", label], best["jacobian", label]
        row[f"predict s ({label})"], row[f"jacobian s ({label})"] = p, j
        print(f"{label:>16} {p:>10.2f} {work / p / 1e6:>12.2f} {j:>11.2f} {j / p:>12.2f}")
    d, f = "defaults", "forward options"
    print(f"defaults / forward options: predict {best['predict', d] / best['predict', f]:.2f}x, "
          f"jacobian {best['jacobian', d] / best['jacobian', f]:.2f}x")
    if args.json:
        print(json.dumps({"benchmark": "calibration_cost", "device": str(jax.devices()[0]), **row}))


if __name__ == "__main__":
    main()
