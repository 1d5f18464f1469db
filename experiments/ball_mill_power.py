"""The seed's ball mill (section 4): power draw and torque against speed, the sensitivity of
Figure 6a (eps = 0.5, 0.8; mu = 0.25), and dP/dmu, dP/deps from forward-mode AD checked
against central finite differences of the ensemble mean.

    python experiments/ball_mill_power.py                    # the full study, ~1 h on 2 cores
    python experiments/ball_mill_power.py --speeds 0.8 --members 1 --variants base --derivative-speeds

Writes results/ball_mill/{power.json, power_speed.png} (JSON rewritten after every point, so
an interrupted study keeps what it measured). Scalings: see dem_jax/scenarios/ball_mill.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import time

import jax
import numpy as np

from dem_jax import plot
from dem_jax.io import write_json
from dem_jax.scenarios import ball_mill as bm

VARIANTS = {"base": {}, "eps0.5": {"eps": 0.5}, "eps0.8": {"eps": 0.8}, "mu0.25": {"mu": 0.25}}
SEED = {"N = 80 %: 3e5 W/m (seed, Fig. 5c)": ([0.8], [3e5])}


def sem(x):
    x = np.asarray(x, float)
    return float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def figure(report: dict, out: pathlib.Path) -> None:
    speeds = [r["speed"] for r in next(iter(report["curves"].values()))]
    curves = {k: ([r["power"] for r in v], [r["power_sem"] for r in v]) for k, v in report["curves"].items()}
    torque = {k: ([r["torque"] for r in v], [r["torque_sem"] for r in v]) for k, v in report["curves"].items()}
    mill = report["mill"]
    fig = plot.plot_power_speed(speeds, curves, torque, SEED,
                                title=f"2-D ball mill, D = {mill['diameter']} m, fill {np.mean(report['fills']):.2f}; "
                                      f"{mill['measure']} rev measured")
    plot.save(fig, out / "power_speed.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3])
    ap.add_argument("--members", type=int, default=2, help="particle sets for the base curve")
    ap.add_argument("--variant-members", type=int, default=1)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--derivative-speeds", type=float, nargs="*", default=[0.6, 0.8, 1.0])
    ap.add_argument("--memories", nargs="+", default=["exact", "30", "300"],
                    help="[steps] gradient memories of the AD estimates ('exact': none)")
    ap.add_argument("--h", type=float, default=0.1, help="finite-difference step in mu and eps")
    ap.add_argument("--spin-up", type=float, default=1.0, help="revolutions before measuring")
    ap.add_argument("--measure", type=float, default=1.5, help="revolutions measured")
    ap.add_argument("--out", default="results/ball_mill")
    ap.add_argument("--replot", action="store_true", help="only redraw the figure from OUT/power.json")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    if args.replot:
        report = json.loads((out / "power.json").read_text())
        figure(report, out)
        return
    mill = bm.BallMill(spin_up=args.spin_up, measure=args.measure)
    t0 = time.perf_counter()
    beds = []
    for i in range(max(args.members, args.variant_members)):
        bed, info = bm.prepare(mill, jax.random.PRNGKey(i))
        beds.append(bed)
        print(f"charge {i}: {info['n_balls']} balls, settled fill {info['fill']:.3f} ({time.perf_counter() - t0:.0f} s)")
    cfg = bm.config(mill, beds[0])
    report = {"mill": dataclasses.asdict(mill), "dt": mill.dt, "speeds": args.speeds, "fills": [bm.bed_fill(mill, b) for b in beds],
              "curves": {}, "derivatives": [], "seed": {"power_80": 3e5, "torque_peak": 0.8, "power_peak": 0.9}}
    spun = {}
    for name in args.variants:
        members = args.members if name == "base" else args.variant_members
        params = bm.mill_params(mill, **VARIANTS[name])
        rows = []
        for speed in args.speeds:
            p, tq = [], []
            for m in range(members):
                r = bm.power_draw(mill, beds[m], speed, params=params, cfg=cfg)
                cfg = r["config"]  # capacities grown once are kept
                p.append(r["power"])
                tq.append(r["torque"])
                if name == "base":
                    spun[(speed, m)] = r["state"]
            rows.append({"speed": speed, "power": float(np.mean(p)), "power_sem": sem(p), "torque": float(np.mean(tq)),
                         "torque_sem": sem(tq), "members": p})
            print(f"{name:7s} N = {100 * speed:5.1f} %: power {np.mean(p) / 1e3:7.1f} kW/m, torque {np.mean(tq) / 1e3:7.1f} kN m/m"
                  f"  ({time.perf_counter() - t0:.0f} s)")
            report["curves"][name] = rows
            write_json(out / "power.json", report)
    for speed in args.derivative_speeds:
        params = bm.mill_params(mill)
        memories = {m: (None if m == "exact" else float(m)) for m in args.memories}
        ad = {m: [] for m in memories}
        fd = {"mu": [], "eps": []}
        for m in range(args.members):
            state = spun.get((speed, m)) or bm.power_draw(mill, beds[m], speed, params=params, cfg=cfg)["state"]
            for label, memory in memories.items():
                ad[label].append(bm.power_jacobian(mill, state, params, cfg, speed, gradient_memory=memory)[1])
            for j, (pname, base) in enumerate((("mu", mill.mu), ("eps", mill.eps))):
                up = bm.window_power(mill, state, bm.mill_params(mill, **{pname: base + args.h}), cfg, speed)
                down = bm.window_power(mill, state, bm.mill_params(mill, **{pname: base - args.h}), cfg, speed)
                fd[pname].append((up - down) / (2 * args.h))
        row = {"speed": speed, "members": args.members, "h": args.h,
               "fd": {k: {"mean": float(np.mean(v)), "sem": sem(v), "members": v} for k, v in fd.items()},
               "ad": {label: {"dP/dmu": float(np.mean([g[0] for g in v])), "dP/deps": float(np.mean([g[1] for g in v])),
                              "members": v} for label, v in ad.items()}}
        report["derivatives"].append(row)
        write_json(out / "power.json", report)
        print(f"N = {100 * speed:.0f} %: FD dP/dmu {row['fd']['mu']['mean']:.4g} +- {row['fd']['mu']['sem']:.2g}, "
              f"dP/deps {row['fd']['eps']['mean']:.4g} +- {row['fd']['eps']['sem']:.2g} W/m; AD "
              + "; ".join(f"{k}: {v['dP/dmu']:.4g}, {v['dP/deps']:.4g}" for k, v in row["ad"].items())
              + f"  ({time.perf_counter() - t0:.0f} s)")
    figure(report, out)
    report["wall_s"] = time.perf_counter() - t0
    write_json(out / "power.json", report)
    print(f"wrote {out / 'power.json'} and {out / 'power_speed.png'} in {report['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
