"""Rolling friction in the 3-D shear cell: nu per load against mu_r at fixed mu, on samples
prepared once (at mu_r = 0) and sheared at each mu_r (contact model linear-rolling).

    python experiments/shear_cell_rolling.py                 # 1 sample, mu_r 0 .. 0.3, about 70 s on 2 cores
    python experiments/shear_cell_rolling.py --members 4 --mu-r 0 0.1

Writes results/shear_cell_rolling.json (nu (mu_r, member, load) and the settings).
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from dem_jax.io import write_json
from dem_jax.scenarios import shear_tester as st
from dem_jax.scenarios.shear_cell_3d import ShearCell3D


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mu-r", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.2, 0.3])
    ap.add_argument("--mu", type=float, default=0.3, help="particle and wall friction (default 0.3)")
    ap.add_argument("--members", type=int, default=1, help="samples, keys 1, 2, ... (default 1)")
    ap.add_argument("--out", default="results/shear_cell_rolling.json")
    args = ap.parse_args()
    cell = ShearCell3D(n_particles=150, width=7e-3, loads=(2.0, 1.0), stage_shear=0.3e-3, preshear=0.5e-3, mu_r=0.0)
    t0 = time.perf_counter()
    nus = np.zeros((len(args.mu_r), args.members, len(cell.loads)))
    for m in range(args.members):
        state, config = st.prepare(cell, jax.random.key(1 + m))
        run = jax.jit(lambda s, p: st.shear_run(cell, s, p, config))
        for i, mu_r in enumerate(args.mu_r):
            final, rec = run(state, st.tester_params(cell, mu=args.mu, mu_r=mu_r))
            if int(final.diag.flags):
                raise SystemExit(f"sample {m} at mu_r = {mu_r}: error flags {int(final.diag.flags)}")
            nus[i, m] = np.asarray(st.effective_friction(cell, rec["shear"], rec["normal"]))
            print(f"sample {m}, mu_r = {mu_r:g}: nu = {np.round(nus[i, m], 3).tolist()} at {list(cell.loads)} N",
                  flush=True)
    seconds = time.perf_counter() - t0
    print(f"{seconds:.0f} s")
    write_json(args.out, {"mu": args.mu, "mu_r": args.mu_r, "loads": list(cell.loads), "nu": nus.tolist(),
                          "n_particles": cell.n_particles, "width": cell.width, "seconds": seconds})


if __name__ == "__main__":
    main()
