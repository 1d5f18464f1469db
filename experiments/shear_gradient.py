"""Which gradient of the shear tester can a calibration trust?

For the default tester at mu = 0.6 (eps = 0.5, wall friction tied to mu), compares the
ensemble-mean forward-mode derivative d nu_k / d mu for several gradient memories (steps;
None = exact derivative of the whole run) with central differences of the ensemble-mean
nu (step h), over M particle sets. Writes results/shear_gradient.json and prints the table.

    python experiments/shear_gradient.py                    # M = 6, mu = 0.6, ~2 min on 2 cores
    python experiments/shear_gradient.py --mu 1.0
    python experiments/shear_gradient.py --memories 100,200,1000,none   # exact derivatives blow up
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax

from calibration.model import members_mean
from calibration.shear import ShearModel
from calibration.transforms import ParameterSpace
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import shear_tester as st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=6)
    ap.add_argument("--mu", type=float, default=0.6)
    ap.add_argument("--h", type=float, default=0.1, help="finite-difference step in mu")
    ap.add_argument("--memories", default="25,50,100")
    ap.add_argument("--out", default="results/shear_gradient.json")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    tester = st.ShearTester()
    space = ParameterSpace.of(["mu"])
    model = ShearModel(tester, [jax.random.key(i) for i in range(args.members)], space, fixed={"eps": tester.eps})
    u = space.to_unconstrained({"mu": args.mu})
    dmu_du = space.jacobian_diag(u)[0]
    rows = []
    t0 = time.perf_counter()
    up = model.predict(space.to_unconstrained({"mu": args.mu + args.h})).outcomes
    down = model.predict(space.to_unconstrained({"mu": args.mu - args.h})).outcomes
    fd, fd_sem = members_mean((up - down) / (2 * args.h))  # paired: same particle sets
    t_fd = time.perf_counter() - t0
    rows.append({"estimator": f"FD of ensemble mean, h = {args.h}", "dnu_dmu": fd.tolist(), "sem": fd_sem.tolist(),
                 "seconds": t_fd})
    for m in args.memories.split(","):
        memory = None if m.strip().lower() == "none" else float(m)
        mod = model.with_space(space, model.fixed)
        mod.gradient_memory = memory
        mod._setup()
        t0 = time.perf_counter()
        ev = mod.evaluate(u)
        d, d_sem = members_mean(ev.jac[..., 0] / dmu_du)
        rows.append({"estimator": f"AD, memory = {memory} steps", "dnu_dmu": d.tolist(), "sem": d_sem.tolist(),
                     "seconds": time.perf_counter() - t0})
    print(f"d nu / d mu at mu = {args.mu}, {args.members} samples, loads {list(tester.loads)} N")
    for r in rows:
        cells = "  ".join(f"{v:9.3g} +- {s:7.2g}" for v, s in zip(r["dnu_dmu"], r["sem"]))
        print(f"{r['estimator']:32s} {cells}   ({r['seconds']:.0f} s incl. compile)")
    write_json(pathlib.Path(args.out), {"mu": args.mu, "members": args.members, "loads": list(tester.loads), "rows": rows})


if __name__ == "__main__":
    main()
