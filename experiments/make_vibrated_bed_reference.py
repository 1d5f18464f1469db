"""Make the synthetic vibrated-bed reference: our own simulator at known restitution and
friction, with particle sets (keys 1000 ...) other than those the calibration simulates
(keys 0 ...).

    python experiments/make_vibrated_bed_reference.py        # the shipped file: eps = 0.7, 24 samples
    python experiments/make_vibrated_bed_reference.py --eps 0.5 --members 12 --out my_reference.csv
    python experiments/make_vibrated_bed_reference.py --config my_bed.toml --out mine.csv  # dem-jax show-config vibrated-bed

The sigmas are the standard errors of the ensemble means over the samples.
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
import time

from calibration.job import synthetic_reference
from calibration.reference import VIBRATED_BED_REFERENCE, save_reference
from calibration.vibrated_bed import EXPERIMENT, read_bed_test
from dem_jax.ensemble import use_cpu_cores


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--eps", type=float, default=0.7, help="true restitution (particles and walls, tied)")
    ap.add_argument("--mu", type=float, default=0.5, help="true friction (particles and walls, tied)")
    ap.add_argument("--members", type=int, default=24)
    ap.add_argument("--first-key", type=int, default=1000)
    ap.add_argument("--config", help="a settings file (dem-jax show-config vibrated-bed)")
    ap.add_argument("--out", default=str(VIBRATED_BED_REFERENCE))
    args = ap.parse_args()
    use_cpu_cores()
    test = read_bed_test(args.config) if args.config else EXPERIMENT.setup(False)
    t0 = time.perf_counter()
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True).stdout.strip()
    meta = {
        "quantity": "h_over_d: centre-of-mass height above the base's mean position / mean diameter; v2: mean "
                    "squared speed; time averages over the measured cycles, one row per shaking strength",
        "source": f"synthetic: dem-jax {commit}, experiments/make_vibrated_bed_reference.py, "
                  f"{datetime.date.today().isoformat()}",
        "bed": repr(test.bed),
    }
    ref = synthetic_reference(EXPERIMENT, test, {"eps": args.eps, "mu": args.mu}, args.members, args.first_key,
                              meta=meta)
    save_reference(args.out, ref)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.0f} s\n{ref.text()}")


if __name__ == "__main__":
    main()
