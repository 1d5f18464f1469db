"""The slot hopper in 3-D (a periodic slice of spheres along the slot): the discharge rate
against the slot width, fitted with Beverloo's law for a slot, W = C rho_b sqrt(g) (D - k d)^(3/2)
per metre of slot.

    python experiments/hopper_3d.py                          # slots of 2-4 cm, one fill each (~15 min on 2 cores)
    python experiments/hopper_3d.py --members 2              # two fills a slot: standard errors
    python experiments/hopper_3d.py --small --outlets 0.02 0.025   # a quick check of the script

Writes results/hopper_3d/{beverloo.json, beverloo.png, discharge.png}. Scalings and defaults:
dem_jax/scenarios/hopper_3d.py.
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
from dem_jax.scenarios import hopper as H
from dem_jax.scenarios import hopper_3d as H3


def mean_sem(x):
    x = np.asarray(x, float)
    return float(x.mean()), (float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan"))


def one_fill(h: H3.SlotHopper3D, key) -> dict:
    t0 = time.perf_counter()
    bed = H3.fill(h, key)
    t_fill = time.perf_counter() - t0
    out = H3.discharge(h, bed)
    return {"rate": out["rate"], "bulk_density": H3.bulk_density(h, bed), "t": out["t"].tolist(),
            "discharged": out["discharged"].tolist(), "total": out["total"], "n": int(bed.n),
            "fill_s": t_fill, "run_s": time.perf_counter() - t0 - t_fill}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--outlets", type=float, nargs="+", default=[0.02, 0.025, 0.03, 0.04], help="slot widths D [m]")
    ap.add_argument("--members", type=int, default=1, help="independent fills per slot")
    ap.add_argument("--duration", type=float, default=None, help="[s] of discharge (default the hopper's)")
    ap.add_argument("--small", action="store_true", help="the small test hopper (a quick check of the script)")
    ap.add_argument("--out", default="results/hopper_3d")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = H3.SlotHopper3D.small() if args.small else H3.SlotHopper3D()
    if args.duration:
        base = dataclasses.replace(base, duration=args.duration)
    rows = []
    for D in args.outlets:
        h = dataclasses.replace(base, outlet=D)
        fills = [one_fill(h, jax.random.key(k)) for k in range(args.members)]
        m, s = mean_sem([f["rate"] for f in fills])
        rows.append({"outlet": D, "D_over_d": D / h.d_mean, "rate": m, "rate_sem": s, "n_spheres": fills[0]["n"],
                     "bulk_density": float(np.mean([f["bulk_density"] for f in fills])), "fills": fills})
        print({k: v for k, v in rows[-1].items() if k != "fills"}, [round(f["fill_s"] + f["run_s"]) for f in fills],
              flush=True)
        write_json(out / "beverloo.json", {"hopper": dataclasses.asdict(base), "rows": rows})
    rho_b = float(np.mean([r["bulk_density"] for r in rows]))
    D, W = np.array([r["outlet"] for r in rows]), np.array([r["rate"] for r in rows])
    report = {"hopper": dataclasses.asdict(base), "rows": rows, "bulk_density": rho_b, "d_mean": base.d_mean}
    if len(rows) >= 3:
        fit = H.beverloo_fit(D, W, base.d_mean, rho_b)
        report["fit"] = {"C": fit["C"], "k": fit["k"], "residuals": fit["residuals"].tolist(),
                         "relative_residuals": (fit["residuals"] / W).tolist()}
        print(report["fit"], flush=True)
    write_json(out / "beverloo.json", report)

    plt = plot._plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for r in rows:
        f = r["fills"][0]
        ax.plot(f["t"], f["discharged"], label=f"D = {100 * r['outlet']:.1f} cm")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("discharged [kg per m of slot]")
    ax.legend(fontsize=7)
    plot.save(fig, out / "discharge.png")
    if "fit" in report:
        plot.save(H.beverloo_figure(D, W, [r["rate_sem"] for r in rows], report["fit"], base.d_mean, rho_b,
                                    "3-D slot, Beverloo"), out / "beverloo.png")


if __name__ == "__main__":
    main()
