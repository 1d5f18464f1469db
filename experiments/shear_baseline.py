"""Gradient (Adam on forward-mode derivatives) vs gradient-free (Nelder-Mead) calibration of
the shear tester on the same loss, the same samples and the same start.

Reports, for each method, the simulator runs (one per sample per evaluation) and the wall
time until the loss first falls to within ``--tol`` of the best loss either method found,
and the final fitted value. Writes results/shear_baseline.json.

    python experiments/shear_baseline.py                                  # ~12 min on 2 cores
    python experiments/shear_baseline.py --reference calibration/data/shear_seed.csv --start 0.4
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax
import numpy as np
from scipy.optimize import minimize

from calibration import fit as fitting
from calibration.reference import SYNTHETIC_REFERENCE, load_reference
from calibration.shear import ShearModel
from calibration.transforms import ParameterSpace
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import shear_tester as st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference", default=str(SYNTHETIC_REFERENCE))
    ap.add_argument("--members", type=int, default=6)
    ap.add_argument("--start", type=float, default=1.0, help="start mu")
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--tol", type=float, default=0.1, help="absolute loss tolerance for 'reached'")
    ap.add_argument("--out", default="results/shear_baseline.json")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    ref = load_reference(args.reference)
    tester = st.ShearTester(loads=ref.conditions)
    space = ParameterSpace.of(["mu"])
    model = ShearModel(tester, [jax.random.key(i) for i in range(args.members)], space, fixed={"eps": tester.eps})
    u0 = space.to_unconstrained({"mu": args.start})
    scale, _ = fitting.start_scale(model, ref, u0)
    model.predict(u0 + 0.1)  # compile outside the timings
    model.evaluate(u0)
    model.n_calls = 0

    runs = {}
    t0 = time.perf_counter()
    rec = fitting.fit_one(model, ref, {"mu": args.start}, scale, fitting.FitSettings(max_iterations=args.iterations))
    runs["adam (forward-mode gradient)"] = {
        "loss": rec.loss, "calls": [model.n_members * (i + 1) for i in range(len(rec.loss))], "wall": rec.wall,
        "mu": [float(space.to_physical(u)["mu"]) for u in rec.u],
    }
    del t0

    model.n_calls = 0
    trace = {"loss": [], "calls": [], "wall": [], "mu": []}
    t0 = time.perf_counter()

    def objective(u):
        ev = model.predict(np.asarray(u))
        loss, _ = fitting.chi2(ev.mean, ref, scale)
        trace["loss"].append(loss)
        trace["calls"].append(model.n_calls)
        trace["wall"].append(time.perf_counter() - t0)
        trace["mu"].append(float(space.to_physical(np.asarray(u))["mu"]))
        return loss

    minimize(objective, u0, method="Nelder-Mead", options={"xatol": 0.01, "fatol": 0.01, "maxfev": 40,
                                                           "initial_simplex": [[u0[0]], [u0[0] - 0.3]]})
    runs["nelder-mead (gradient-free)"] = trace

    best = min(min(r["loss"]) for r in runs.values())
    target = best + args.tol
    table = {}
    print(f"reference {args.reference}; start mu = {args.start}; {args.members} samples; "
          f"target loss <= {target:.3f} (best {best:.3f} + {args.tol})")
    for name, r in runs.items():
        hit = next((i for i, v in enumerate(r["loss"]) if v <= target), None)
        i_best = int(np.argmin(r["loss"]))
        row = {"reached": hit is not None, "evaluations": None if hit is None else hit + 1,
               "simulator_runs": None if hit is None else r["calls"][hit],
               "wall_s": None if hit is None else r["wall"][hit], "best_loss": r["loss"][i_best],
               "best_mu": r["mu"][i_best], "total_runs": r["calls"][-1], "total_wall_s": r["wall"][-1]}
        table[name] = row
        reached = (f"{row['evaluations']} evaluations, {row['simulator_runs']} simulator runs, {row['wall_s']:.0f} s"
                   if hit is not None else "not reached")
        print(f"  {name:30s} {reached};  best mu = {row['best_mu']:.3f}, loss {row['best_loss']:.3f}")
    write_json(pathlib.Path(args.out), {"reference": args.reference, "start": args.start, "members": args.members,
                                        "target_loss": target, "table": table, "runs": runs})


if __name__ == "__main__":
    main()
