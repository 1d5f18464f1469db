"""Our shear tester beside the seed's (section 12, Figure 25): mu = 0.75, eps = 0.5.

Prints the nu table (ours: ensemble mean +- standard error over M particle sets) beside the
seed's 0.51, 0.54, 0.73, 0.78, the inertial numbers, the largest overlap, and writes
results/shear_seed_comparison.{json,png} (the Figure 25 analogue for sample 0).

    python experiments/shear_seed_comparison.py              # M = 8, ~2 min on 2 cores
    python experiments/shear_seed_comparison.py --stage-shear 3.2e-3 --members 4   # longer load states
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib

import jax
import numpy as np

from calibration.model import members_mean
from calibration.reference import SEED_REFERENCE, load_reference
from calibration.shear import ShearModel
from calibration.transforms import ParameterSpace
from dem_jax import plot
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import shear_tester as st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--stage-shear", type=float, default=None, help="[m] chamber travel per load state")
    ap.add_argument("--out", default="results/shear_seed_comparison")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    tester = st.ShearTester()
    if args.stage_shear:
        tester = dataclasses.replace(tester, stage_shear=args.stage_shear)
    seed = load_reference(SEED_REFERENCE)
    space = ParameterSpace.of(["mu"])
    model = ShearModel(tester, [jax.random.key(i) for i in range(args.members)], space, fixed={"eps": 0.5})
    u = space.to_unconstrained({"mu": 0.75})
    ev = model.predict(u)
    plain = ev.outcomes
    trace = model.trace(u)
    height = float(np.mean(trace["lid_y"]))
    inertial = st.inertial_numbers(tester, height)
    mean, sem = members_mean(plain)
    print(f"mu = 0.75, eps = 0.5; {args.members} samples of {tester.n_particles} discs; stage shear "
          f"{tester.stage_shear * 1e3:.2f} mm at {tester.shear_speed} m/s")
    print("normal force [N]   seed nu   ours nu (mean +- sem)   members std   inertial number")
    std = plain.std(0, ddof=1)
    for i, load in enumerate(tester.loads):
        print(f"{load:16.0f}   {seed.values[i]:.2f}      {mean[i]:.3f} +- {sem[i]:.3f}          {std[i]:.3f}         {inertial[i]:.2g}")
    out = pathlib.Path(args.out)
    disp = trace["time"] * tester.shear_speed * 1e3
    edges = np.arange(1, len(tester.loads)) * tester.stage_shear * 1e3
    plot.save(plot.plot_shear_trace(disp, trace["shear"], trace["normal"], edges, load=trace["load"],
                                    title="shear tester, mu = 0.75, eps = 0.5 (sample 0)"), out.with_suffix(".png"))
    write_json(out.with_suffix(".json"), {
        "loads": list(tester.loads), "seed_nu": seed.values.tolist(), "nu_mean": mean.tolist(), "nu_sem": sem.tolist(),
        "nu_members": plain.tolist(), "inertial_number": inertial.tolist(), "sample_height_m": height,
        "tester": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(tester).items()},
    })


if __name__ == "__main__":
    main()
