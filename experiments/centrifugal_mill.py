"""The seed's centrifugal mill (section 5, Figure 10): charge profiles at 25, 50 and 75 %
loading in the arm frame, their steadiness, and the torque and power, over an ensemble of
charges, and the derivatives of power, torque and steadiness with respect to mu and eps
(central differences on the same charges).

    python experiments/centrifugal_mill.py                      # 3 loadings, 1 member, ~10 min on 2 cores
    python experiments/centrifugal_mill.py --loadings 0.25 --members 3
    python experiments/centrifugal_mill.py --members 3 --derivatives 0.5   # and d(power)/d(mu, eps) at 50 %

Writes results/centrifugal_mill/{centrifugal_mill.json, profiles.png}. Scalings and the
frames: dem_jax/scenarios/centrifugal_mill.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib

import jax
import numpy as np

from dem_jax import plot
from dem_jax.io import write_json
from dem_jax.scenarios import centrifugal_mill as cm

SEED = {0.25: "unsteady: a distorted three-pointed shape flopping about, spraying particles",
        0.5: "steady, rotating with the mill", 0.75: "steady, rotating with the mill"}


def mean_sem(x):
    x = np.asarray(x, float)
    return float(x.mean()), (float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan"))


def figure(runs: dict, mill: cm.CentrifugalMill, out: pathlib.Path) -> None:
    plt = plot._plt()
    fig, axes = plt.subplots(1, len(runs), figsize=(4 * len(runs), 4.2), squeeze=False)
    t = np.linspace(0, 2 * np.pi, 200)
    R = mill.radius
    for ax, (loading, r) in zip(axes[0], runs.items()):
        ax.imshow(r["profile"].T, origin="lower", extent=(-R, R, -R, R), cmap="Greys", vmin=0, vmax=1)
        ax.plot(R * np.cos(t), R * np.sin(t), "k", lw=1)
        ax.annotate("", xy=(0.9 * R, 0), xytext=(0.5 * R, 0), arrowprops=dict(arrowstyle="->", color="r"))
        ax.set_title(f"{int(100 * loading)} %: steadiness {r['steadiness']:.3f}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("time-averaged occupancy in the arm frame (arrow: outward along the arm)", fontsize=9)
    plot.save(fig, out / "profiles.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--loadings", type=float, nargs="+", default=[0.25, 0.5, 0.75])
    ap.add_argument("--members", type=int, default=1, help="jittered charges per loading")
    ap.add_argument("--spin-up", type=float, default=3.0, help="arm revolutions before measuring")
    ap.add_argument("--measure", type=float, default=4.0, help="arm revolutions measured")
    ap.add_argument("--derivatives", type=float, metavar="LOADING", default=None,
                    help="d(power, torque, steadiness)/d(mu, eps) at this loading: central differences over the "
                         "same charges (common random numbers)")
    ap.add_argument("--rel-step", type=float, default=0.1, help="relative step of the central differences")
    ap.add_argument("--out", default="results/centrifugal_mill")
    args = ap.parse_args()
    if args.members < 1 or not 0 < args.rel_step < 0.5:
        ap.error(f"--members >= 1 and 0 < --rel-step < 0.5 (got {args.members}, {args.rel_step})")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report, runs = {"seed": {str(k): v for k, v in SEED.items()}, "loadings": {}}, {}
    for loading in args.loadings:
        mill = cm.CentrifugalMill(loading=loading, spin_up=args.spin_up, measure=args.measure)
        members = [cm.simulate(mill, cm.prepare(mill, jax.random.PRNGKey(k))) for k in range(args.members)]
        row = {"mill": dataclasses.asdict(mill), "n_discs": members[0]["n_discs"],
               "wall_time": float(sum(m["wall_time"] for m in members))}
        for name in ("steadiness", "torque", "power"):
            row[name], row[name + "_sem"] = mean_sem([m[name] for m in members])
        report["loadings"][str(loading)] = row
        runs[loading] = {"profile": np.mean([m["profile"] for m in members], axis=0), "steadiness": row["steadiness"]}
        print(loading, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items() if k != "mill"}, flush=True)
        write_json(out / "centrifugal_mill.json", report)
    figure(runs, mill, out)
    if args.derivatives is not None:
        mill = cm.CentrifugalMill(loading=args.derivatives, spin_up=args.spin_up, measure=args.measure)
        charges = [cm.prepare(mill, jax.random.PRNGKey(k)) for k in range(args.members)]
        report["derivatives"] = {"loading": args.derivatives}
        for param, value in (("mu", mill.mu), ("eps", mill.eps)):
            h = args.rel_step * value
            per = []
            for c in charges:
                up, down = (cm.simulate(mill, c, **{param: value + sign * h}) for sign in (1, -1))
                per.append({k: (up[k] - down[k]) / (2 * h) for k in ("power", "torque", "steadiness")})
                print(f"d/d{param}", {k: round(v, 4) for k, v in per[-1].items()}, flush=True)
            report["derivatives"][param] = {"value": value, "step": h, "members": per,
                                            **{k: mean_sem([p[k] for p in per]) for k in per[0]}}
            print(f"d/d{param} at {args.derivatives:g} loading: "
                  + ", ".join(f"{k} {report['derivatives'][param][k][0]:.4g} +- {report['derivatives'][param][k][1]:.2g}"
                              for k in per[0]), flush=True)
            write_json(out / "centrifugal_mill.json", report)


if __name__ == "__main__":
    main()
