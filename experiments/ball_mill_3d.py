"""The seed's ball mill (section 4) in 3-D: power draw and torque against speed for a periodic
slice of spheres (dem_jax/scenarios/ball_mill_3d.py), beside the 2-D mill's curve.

    python experiments/ball_mill_3d.py                     # scale 20, 5 speeds, ~25 min on 2 cores
    python experiments/ball_mill_3d.py --speeds 0.8 --members 1

Writes results/ball_mill_3d/{power.json, power_speed.png} (JSON rewritten after every point).
Power per metre scales as D^2.5 at a fixed Froude number (charge mass ~ D^2, lever ~ D,
speed ~ D^-1/2); the JSON and the table give it scaled up to the seed's 5 m mill beside the
seed's figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import time

import jax
import numpy as np
from scipy import stats

from dem_jax import plot
from dem_jax.io import write_json
from dem_jax.scenarios import ball_mill_3d as bm3

SEED_POWER_80 = 3e5  # [W/m] the seed's power at N = 80 % (Fig. 5c)


def sem(x) -> float:
    return float(stats.sem(x)) if len(x) > 1 else float("nan")


def figure(report: dict, out: pathlib.Path) -> None:
    rows, mill, scale = report["rows"], report["mill"], report["scale"]
    curves = {"3-D slice": ([r["power"] for r in rows], [r["power_sem"] for r in rows])}
    torque = {"3-D slice": ([r["torque"] for r in rows], [r["torque_sem"] for r in rows])}
    seed = {f"seed N = 80 %, / {scale:g}^2.5": ([0.8], [SEED_POWER_80 / report["power_scale_to_seed"]])}
    fig = plot.plot_power_speed([r["speed"] for r in rows], curves, torque, seed,
                                title=f"3-D ball mill slice, D = {mill['diameter']} m, L = {mill['length']} m, "
                                      f"fill {np.mean(report['fills']):.2f}; {mill['measure']} rev measured")
    plot.save(fig, out / "power_speed.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", type=float, default=20.0, help="the seed's mill shrunk by this in diameter")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.6, 0.8, 0.9, 1.0, 1.2])
    ap.add_argument("--members", type=int, default=1, help="charges (particle sets) per speed")
    ap.add_argument("--spin-up", type=float, default=0.75, help="revolutions before measuring")
    ap.add_argument("--measure", type=float, default=1.0, help="revolutions measured")
    ap.add_argument("--out", default="results/ball_mill_3d")
    ap.add_argument("--replot", action="store_true", help="only redraw the figure from OUT/power.json")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    if args.replot:
        figure(json.loads((out / "power.json").read_text()), out)
        return
    mill = bm3.BallMill3D.scaled(args.scale, spin_up=args.spin_up, measure=args.measure)
    up = args.scale**2.5  # power per metre to the seed's mill at the same Froude number
    t0 = time.perf_counter()
    beds, fills = [], []
    for i in range(args.members):
        bed, info = bm3.prepare(mill, jax.random.PRNGKey(i))
        beds.append(bed)
        fills.append(info["fill"])
        print(f"charge {i}: {info['n_balls']} balls, settled fill {info['fill']:.3f} ({time.perf_counter() - t0:.0f} s)")
    cfg = bm3.config(mill, beds[0])
    report = {"mill": dataclasses.asdict(mill), "scale": args.scale, "dt": mill.dt, "fills": fills,
              "power_scale_to_seed": up, "seed": {"power_80": SEED_POWER_80}, "rows": []}
    for speed in args.speeds:
        p, tq = [], []
        for bed in beds:
            r = bm3.power_draw(mill, bed, speed, cfg=cfg)
            cfg = r["config"]
            p.append(r["power"])
            tq.append(r["torque"])
        row = {"speed": speed, "power": float(np.mean(p)), "power_sem": sem(p), "torque": float(np.mean(tq)),
               "torque_sem": sem(tq), "power_at_seed_scale": float(np.mean(p)) * up, "members": p}
        report["rows"].append(row)
        write_json(out / "power.json", report)
        print(f"N = {100 * speed:5.1f} %: power {row['power']:8.1f} W/m ({row['power_at_seed_scale'] / 1e3:6.1f} kW/m at "
              f"5 m), torque {row['torque']:7.2f} N m/m  ({time.perf_counter() - t0:.0f} s)")
    figure(report, out)
    report["wall_s"] = time.perf_counter() - t0
    write_json(out / "power.json", report)
    print(f"wrote {out / 'power.json'} and {out / 'power_speed.png'} in {report['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
