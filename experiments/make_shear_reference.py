"""Make the synthetic shear-tester reference: our own simulator at known parameters, with
particle sets (keys 1000 ...) other than those the calibration simulates (keys 0 ...).

    python experiments/make_shear_reference.py            # the shipped file: 96 samples, 8 min on 2 cores
    python experiments/make_shear_reference.py --mu 0.9 --members 24 --out my_reference.csv
    python experiments/make_shear_reference.py --shape 0.7 4 --members 24 --out shaped.csv   # super-ellipses
    python experiments/make_shear_reference.py --config my_tester.toml --out mine.csv       # a tester file
    python experiments/make_shear_reference.py --dim 3                 # the 3-D cell's file: mu = 0.4, 24 samples

nu_sigma is the standard error of the ensemble mean over the samples.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import subprocess
import time

from calibration.job import synthetic_reference
from calibration.reference import SYNTHETIC_REFERENCE, SYNTHETIC_REFERENCE_3D, save_reference
from calibration.shear import SHEAR_CELL_3D, SHEAR_TESTER
from dem_jax.ensemble import use_cpu_cores
from dem_jax.scenarios import shear_cell_3d
from dem_jax.scenarios import shear_tester as st


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dim", type=int, choices=[2, 3], default=2, help="2: the 2-D tester; 3: the 3-D cell")
    ap.add_argument("--mu", type=float, default=None, help="true friction (particle and wall, tied; default 0.7, "
                    "3-D 0.4)")
    ap.add_argument("--members", type=int, default=None, help="samples (default 96, 3-D 24)")
    ap.add_argument("--first-key", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=24, help="samples per vmapped batch")
    ap.add_argument("--shape", type=float, nargs=2, default=None, metavar=("A", "N"),
                    help="super-ellipse aspect ratio and sharpness of the particles (default: discs)")
    ap.add_argument("--mu-r", type=float, default=None, help="rolling friction (default: none)")
    ap.add_argument("--config", help="a tester settings file (dem-jax show-config shear-tester [--dim 3])")
    ap.add_argument("--out", default=None, help=f"default {SYNTHETIC_REFERENCE}, 3-D {SYNTHETIC_REFERENCE_3D}")
    args = ap.parse_args()
    three = args.dim == 3
    args.mu = args.mu if args.mu is not None else 0.4 if three else 0.7
    args.members = args.members or (24 if three else 96)
    args.out = args.out or str(SYNTHETIC_REFERENCE_3D if three else SYNTHETIC_REFERENCE)
    if three and args.shape is not None:
        ap.error("--shape is for the 2-D tester (the 3-D cell has spheres)")
    use_cpu_cores()  # members side by side, one per core
    if three:
        tester = shear_cell_3d.read_cell(args.config) if args.config else shear_cell_3d.ShearCell3D()
    else:
        tester = st.read_tester(args.config) if args.config else st.ShearTester()
    if args.shape is not None:
        tester = dataclasses.replace(tester, aspect=args.shape[0], sharpness=args.shape[1])
    if args.mu_r is not None:
        tester = dataclasses.replace(tester, mu_r=args.mu_r)
    t0 = time.perf_counter()
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True).stdout.strip()
    meta = {
        "quantity": "effective wall friction nu = shear force / normal force, one value per load state",
        "source": f"synthetic: dem-jax {commit}, experiments/make_shear_reference.py, "
                  f"{datetime.date.today().isoformat()}",
        "true_mu_wall": f"{args.mu} (tied to mu)", "true_eps": f"{tester.eps}",
        "tester": f"{type(tester).__module__}.{type(tester).__name__}(" + ", ".join(
            f"{f.name}={getattr(tester, f.name)!r}" for f in dataclasses.fields(tester)
            if getattr(tester, f.name) != f.default) + ")",
    }
    ref = synthetic_reference(SHEAR_CELL_3D if three else SHEAR_TESTER, tester, {"mu": args.mu}, args.members,
                              args.first_key, args.batch, meta)
    save_reference(args.out, ref)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.0f} s\n{ref.text()}")


if __name__ == "__main__":
    main()
