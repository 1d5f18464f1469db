"""How well can the shear tester pin mu? nu against mu over one ensemble, and the samples a
calibration needs for a given precision.

For each mu (tied wall friction, eps = 0.5) the same M particle sets (keys 1000 ...) are run;
printed: nu per load state (mean +- standard error), the load-state correlation of one
sample, and at each interior mu the precision a calibration would reach: the local slope
d nu / d mu (central differences of the scan, common particle sets) and the members'
covariance give sigma_1, the 1-sigma of the weighted least-squares mu from one sample on
each side (calibration.fit.sandwich_covariance), so that a fit with M_loop model samples
against a reference of M_ref samples reaches sigma_1 * sqrt(1 / M_loop + 1 / M_ref).
Writes results/shear_nu_scan.{json,png}.

    python experiments/shear_nu_scan.py            # 24 sets, mu 0.4 .. 1.2, 8.7 min on 2 cores (shared)
    python experiments/shear_nu_scan.py --mu-r 0.1 --mu 0.65 0.75 0.85 --out results/shear_nu_scan_mu_r0.1
                                                   # with rolling resistance (contact model linear-rolling)
"""

from __future__ import annotations

import argparse
import math
import time

import jax
import numpy as np

from calibration import fit as fitting
from calibration.model import members_mean
from calibration.shear import ShearModel
from calibration.transforms import ParameterSpace
from dem_jax import plot
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import shear_tester as st


def precision(mus, nus, i):
    """(slope (L,), sigma_1, mean load-state correlation) at mus[i] from the scan nus (K, M, L)."""
    slope = (nus[i + 1].mean(0) - nus[i - 1].mean(0)) / (mus[i + 1] - mus[i - 1])
    cov1 = np.cov(nus[i], rowvar=False)  # one sample's covariance
    sd = np.sqrt(np.diag(cov1))
    corr = np.corrcoef(nus[i], rowvar=False)
    # the estimate's variance is sigma_1^2 (1 / M_loop + 1 / M_ref), sigma_1^2 = g cov1 g^T
    # (weights 1 / var, as the calibration's loss; the sandwich does not depend on their scale)
    var = fitting.sandwich_covariance(slope[:, None], sd, cov1)[0, 0]
    off = corr[~np.eye(len(sd), dtype=bool)]
    return slope, math.sqrt(var), float(off.mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=24)
    ap.add_argument("--mu", type=float, nargs="+", default=[0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2])
    ap.add_argument("--first-key", type=int, default=1000)
    ap.add_argument("--target", type=float, default=0.015, help="1-sigma of mu to plan for")
    ap.add_argument("--mu-r", type=float, default=None, help="rolling friction (default: none, the linear model)")
    ap.add_argument("--shape", type=float, nargs=2, default=(1.0, 2.0), metavar=("A", "N"),
                    help="super-ellipse aspect ratio and sharpness of the particles (default 1 2: discs)")
    ap.add_argument("--out", default="results/shear_nu_scan")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    mus = sorted(args.mu)
    tester = st.ShearTester(mu_r=args.mu_r, aspect=args.shape[0], sharpness=args.shape[1])
    space = ParameterSpace.of(["mu"])
    t0 = time.perf_counter()
    model = ShearModel(tester, [jax.random.key(args.first_key + i) for i in range(args.members)], space,
                       fixed={"eps": tester.eps}, progress=True)
    nus = []
    for mu in mus:
        nus.append(model.predict(space.to_unconstrained({"mu": mu})).outcomes)
        mean, sem = members_mean(nus[-1])
        print(f"mu = {mu:.2f}: nu = " + "  ".join(f"{m:.3f} +- {s:.3f}" for m, s in zip(mean, sem))
              + f"   ({time.perf_counter() - t0:.0f} s)", flush=True)
    nus = np.stack(nus)  # (K, M, L)
    rows = []
    print(f"\nprecision (M = {args.members} samples; sigma(M_loop, M_ref) = sigma_1 sqrt(1/M_loop + 1/M_ref)):")
    for i in range(1, len(mus) - 1):
        slope, sigma_1, corr = precision(mus, nus, i)
        need = math.ceil(2 * (sigma_1 / args.target) ** 2)  # M_loop = M_ref = need
        rows.append({"mu": mus[i], "dnu_dmu": slope.tolist(), "sigma_1": sigma_1, "load_correlation": corr,
                     f"members_each_side_for_sigma_{args.target}": need})
        print(f"  mu = {mus[i]:.2f}: dnu/dmu = " + " ".join(f"{v:+.2f}" for v in slope)
              + f"; sigma_1 = {sigma_1:.3f}; load-state correlation {corr:.2f}; "
              f"sigma {args.target} needs {need} samples in the loop and {need} in the reference")
    mean, sem = members_mean(np.moveaxis(nus, 1, 0))  # (K, L)
    write_json(f"{args.out}.json", {
        "members": args.members, "first_key": args.first_key, "mu": mus, "mu_r": args.mu_r, "shape": list(args.shape), "loads_N": list(tester.loads),
        "nu_mean": mean.tolist(), "nu_sem": sem.tolist(), "nu_members": nus.tolist(), "precision": rows,
        "wall_s": time.perf_counter() - t0,
    })
    curves = {f"{load:.0f} N": (mean[:, k], sem[:, k], "o-") for k, load in enumerate(tester.loads)}
    plot.save(plot.plot_curves(mus, curves, xlabel="mu (= mu_wall)", ylabel="nu",
                               title=f"shear tester: nu against mu, {args.members} particle sets"), f"{args.out}.png")
    print(f"wrote {args.out}.json, {args.out}.png ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
