"""The seed's idler-induced segregation on a conveyor belt (section 8, Fig. 18): the
segregation index and the signed separation of a binary mixture against the distance
travelled, the segregation rate, and a sweep over the size ratio D and the mass ratio M.

    python experiments/conveyor_segregation.py --duration 30          # the seed's belt, 90 m (~25 min)
    python experiments/conveyor_segregation.py --sweep --duration 10 --size-ratios 1.5 2 --mass-ratios 0.5 1 2
    python experiments/conveyor_segregation.py --small --duration 3   # a quick check (the tests' belt)

Writes results/conveyor_segregation/{conveyor.json, snapshots.png, index.png} and, with
--sweep, sweep.json. Scalings: dem_jax/scenarios/conveyor.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import time

import jax
import numpy as np

from dem_jax import plot
from dem_jax.io import write_json
from dem_jax.scenarios import conveyor as C
from dem_jax.scenarios.vibration_segregation import separation_rate

SEED = {"300 m": "the upper region of the belt material has become devoid of fines",
        "1350 m": "almost complete separation, small particles adjacent to the belt, the large ones above",
        "rates": "about linear in D and M; the second mechanism 2-4x slower than the first",
        "periods": "fluctuations with periods around 4 s and 65-85 s"}


def run_one(c: C.Conveyor, key, snapshots=None) -> dict:
    t0 = time.perf_counter()
    bed = C.prepare(c, key)
    t_prep = time.perf_counter() - t0
    shots = []
    out = C.simulate(c, bed, progress=True, callback=(lambda s: shots.append(jax.tree_util.tree_map(np.asarray, s.particles)))
                     if snapshots else None)
    t_run = time.perf_counter() - t0 - t_prep
    t = out["t"]
    res = {"counts": c.counts, "times_s": {"prepare": t_prep, "run": t_run},
           "rate_per_s": separation_rate(t, out["separation"]),
           "index_start": float(out["index"][:5].mean()), "index_end": float(out["index"][-5:].mean()),
           "separation_start": float(out["separation"][:5].mean()), "separation_end": float(out["separation"][-5:].mean()),
           "idler_period_s": C.passage_period(t, out["y"]), "mean_vx": float(out["vx"].mean())}
    res["rate_per_m"] = res["rate_per_s"] / c.belt_speed
    return res, out, bed, shots


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=30.0, help="[s] on the belt (x belt speed = distance)")
    ap.add_argument("--small", action="store_true", help="the tests' 1 m span at 1 m/s")
    ap.add_argument("--sweep", action="store_true", help="rates over size ratios D and mass ratios M")
    ap.add_argument("--size-ratios", type=float, nargs="+", default=[1.5, 2.0, 2.5])
    ap.add_argument("--mass-ratios", type=float, nargs="+", default=[1.0])
    ap.add_argument("--out", default="results/conveyor_segregation")
    args = ap.parse_args()
    out_dir = pathlib.Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    make = C.Conveyor.small if args.small else C.Conveyor
    if args.sweep:
        rows = []
        for D in args.size_ratios:
            for M in args.mass_ratios:
                c = make(size_ratio=D, mass_ratio=M, duration=args.duration)
                res, *_ = run_one(c, jax.random.key(0))
                rows.append({"size_ratio": D, "mass_ratio": M, **res})
                print(rows[-1], flush=True)
                write_json(out_dir / "sweep.json", {"seed": SEED, "rows": rows})
        return
    c = make(duration=args.duration)
    res, out, bed, shots = run_one(c, jax.random.key(0), snapshots=True)
    report = {"seed": SEED, "conveyor": dataclasses.asdict(c), "distance_m": float(out["distance"][-1]), **res}
    print({k: v for k, v in report.items() if k not in ("conveyor", "seed")}, flush=True)
    write_json(out_dir / "conveyor.json", report)
    np.savez_compressed(out_dir / "series.npz", t=out["t"], index=out["index"], separation=out["separation"],
                        vx=out["vx"])
    fig = plot.plot_curves(out["distance"], {"segregation index": (out["index"], None, "-"),
                                             "separation (y_large - y_small) / depth": (out["separation"], None, "-")},
                           xlabel="distance travelled [m]", title=f"belt at {c.belt_speed} m/s, D = {c.size_ratio}, "
                                                                  f"M = {c.mass_ratio}")
    plot.save(fig, out_dir / "index.png")
    plt = plot._plt()
    picks = [0, len(shots) // 2, len(shots) - 1]  # the host driver's chunks split the run evenly
    fig, axes = plt.subplots(len(picks), 1, figsize=(10, 2.2 * len(picks)))
    walls = C.belt_walls(c)
    for ax, k in zip(axes, picks):
        p = shots[k]
        plot.plot_snapshot(p.pos, p.radius, walls=walls, ax=ax,
                           title=f"{k / (len(shots) - 1) * out['distance'][-1]:.1f} m")
        ax.collections[0].set_facecolor(np.where(np.asarray(p.material) == 0, "0.3", "0.85"))
        ax.set_xlim(0, c.idler_spacing)
        ax.set_xlabel("")
    plot.save(fig, out_dir / "snapshots.png")


if __name__ == "__main__":
    main()
