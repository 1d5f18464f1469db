"""Which estimator of d nu / d mu should the shear-tester calibration use?

For the default tester (discs unless --shape; eps = 0.5, wall friction tied to mu) at each mu:
every estimator of calibration.estimators on the same M prepared samples (common random
numbers), against a reference: central differences of the ensemble mean over R >= M samples.
Printed per load state: the derivative (mean +- standard error), its bias against the
reference in units of the combined standard error, the simulator runs per member and the wall
time. With --lyapunov, the leading Lyapunov exponents of one sample's shear run (what a
shadowing estimator would cost, and how long exact tangents stay useful).
Writes results/gradient_estimators.json.

    python experiments/gradient_estimators.py                       # mu 0.7, M = 8, R = 24, ~20 min on 2 cores
    python experiments/gradient_estimators.py --mu 0.5 0.9 --lyapunov
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from calibration import estimators as est
from calibration.transforms import ParameterSpace
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import shear_tester as st


def shear_outcome(tester, config, gradient_memory=None):
    """nu per load state of one prepared sample at {mu}, with the run's flags."""

    def outcome(values, state):
        params = st.tester_params(tester, mu=values["mu"])
        final, rec = st.shear_run(tester, state, params, config, gradient_memory=gradient_memory)
        return st.effective_friction(tester, rec["shear"], rec["normal"], 0.02), final.diag.flags

    return outcome


def row(name, e: est.Estimate, ref: est.Estimate):
    z = (e.jacobian[:, 0] - ref.jacobian[:, 0]) / np.hypot(e.stderr[:, 0], ref.stderr[:, 0])
    return {"estimator": name, "method": e.method, "dnu_dmu": e.jacobian[:, 0].tolist(), "stderr": e.stderr[:, 0].tolist(),
            "bias_z": z.tolist(), "runs_per_member": e.runs, "seconds": round(e.seconds, 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mu", type=float, nargs="+", default=[0.7])
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--reference-members", type=int, default=24)
    ap.add_argument("--rel-step", type=float, default=0.1, help="finite-difference and smoothing scale, relative")
    ap.add_argument("--perturbations", type=int, default=4)
    ap.add_argument("--memories", default="100,400", help="gradient memories [steps] of the tangent estimator")
    ap.add_argument("--shape", type=float, nargs=2, default=(1.0, 2.0), metavar=("A", "N"))
    ap.add_argument("--lyapunov", action="store_true")
    ap.add_argument("--quick", action="store_true", help="the job's --quick tester (a smoke run, not a study)")
    ap.add_argument("--out", default="results/gradient_estimators.json")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    if args.reference_members < args.members:
        ap.error("--reference-members must be >= --members")
    tester = st.ShearTester(aspect=args.shape[0], sharpness=args.shape[1])
    if args.quick:
        tester = dataclasses.replace(tester, n_particles=120, width=0.02, stage_shear=0.4e-3, prep_time=0.015)
    space = ParameterSpace.of(["mu"])
    t0 = time.perf_counter()
    states, config = st.prepare_ensemble(tester, [jax.random.key(1000 + i) for i in range(args.reference_members)],
                                         progress=True)
    print(f"prepared {args.reference_members} samples in {time.perf_counter() - t0:.0f} s", flush=True)
    few = jax.tree_util.tree_map(lambda a: a[: args.members], states)
    memories = [float(m) for m in args.memories.split(",") if m]
    out = {"tester": {"aspect": tester.aspect, "sharpness": tester.sharpness, "loads": list(tester.loads)},
           "members": args.members, "reference_members": args.reference_members, "rows": []}
    for mu in args.mu:
        theta = {"mu": mu}
        plain = shear_outcome(tester, config)
        ref = est.finite_differences(plain, space, theta, states, rel_step=args.rel_step)
        smooth, regressed = est.smoothed_both(plain, space, theta, few, args.perturbations, args.rel_step)
        results = [("reference: finite differences, R members", ref),
                   ("finite differences", est.finite_differences(plain, space, theta, few, rel_step=args.rel_step)),
                   ("smoothed", smooth), ("local regression (the same runs)", regressed)]
        for m in memories:
            results.append((f"tangents, memory {m:g} steps",
                            est.tangent(shear_outcome(tester, config, m), space, theta, few)))
        print(f"\nmu = {mu}: d nu / d mu per load state {list(tester.loads)} N; bias in combined standard errors")
        for name, e in results:
            r = row(name, e, ref)
            r["mu"] = mu
            out["rows"].append(r)
            cells = "  ".join(f"{v:+.3f} +- {s:.3f} ({z:+.1f})" for v, s, z in zip(r["dnu_dmu"], r["stderr"], r["bias_z"]))
            print(f"  {name:<42} {cells}   runs/member {e.runs:g}, {e.seconds:.0f} s", flush=True)
        if args.lyapunov:
            one = jax.tree_util.tree_map(lambda a: a[0], states)
            params = st.tester_params(tester, mu=mu)
            ly = est.lyapunov_exponents(one, params, config, directions=4, blocks=20, block_steps=config.rebuild_every * 5)
            lead = float(ly["per_step"].max())
            print(f"  Lyapunov exponents [1/step]: {np.array2string(ly['per_step'], precision=5)} +- "
                  f"{np.array2string(ly['stderr_per_step'], precision=5)}; unstable {ly['unstable']} of 4; "
                  f"e-folding {1 / lead:.0f} steps" if lead > 0 else "", flush=True)
            out.setdefault("lyapunov", []).append({"mu": mu, "per_step": ly["per_step"].tolist(),
                                                    "stderr_per_step": ly["stderr_per_step"].tolist(),
                                                    "unstable_of_4": ly["unstable"], "dt": float(config.dt)})
    out["seconds"] = round(time.perf_counter() - t0)
    write_json(args.out, out)
    print(f"\nwrote {args.out} ({out['seconds']} s)")


if __name__ == "__main__":
    jnp.zeros(())  # jax initialised before the timing starts
    main()
