"""The seed's flows rerun with particle shape: the ball mill at N = 80 % (section 4: "flows very
similar to circles" for aspect ratios 0.5-1 and sharpness 2-5) and the tumbler with blocky
particles (section 10: circles mix at gamma 0.7 / rev with T 0.61 rev, salt cubes at about 2.5
and 0.23), each shape beside discs in the same run of the script.

    python experiments/shape_flows.py mill --shapes 1,2 1,5 0.5,2 0.5,5 --members 2
    python experiments/shape_flows.py tumbler --shapes 1,2 1,8 --members 2 --revolutions 2

A shape is A,n (aspect ratio, sharpness; 1,2 is discs, on the disc path); the drawn sizes are the
major axes and the orientations random. Scalings: the mill is BallMill.scaled() (the seed's / 20,
about 270 balls; the number of bodies follows the shape's area at the same fill), the tumbler
Tumbler.scaled() (a 10 cm drum at the seed's Froude number). Writes results/shape_flows/
{mill,tumbler}.json after every shape, a figure of the outcomes and a snapshot of each shape's
final state.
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
from dem_jax.measure import fits
from dem_jax.scenarios import ball_mill as bm
from dem_jax.scenarios import tumbler as tb


def mean_sem(x) -> tuple[float, float]:
    x = np.asarray(x, float)
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def snapshot(state, path: pathlib.Path, title: str, color=None) -> None:
    p = state.particles
    shapes = None if p.shape == "disc" else (p.semi_axes, p.sharpness, p.angle)
    plot.save(plot.plot_snapshot(p.pos, p.radius, color, state.walls, p.active, title=title, shapes=shapes), path)


def mill_case(aspect, sharpness, args, out, t0) -> dict:
    mill = bm.BallMill.scaled(aspect=aspect, sharpness=sharpness, spin_up=args.spin_up, measure=args.measure)
    power, torque, fills, n = [], [], [], 0
    for i in range(args.members):
        bed, info = bm.prepare(mill, jax.random.PRNGKey(i))
        r = bm.power_draw(mill, bed, args.speed)
        power.append(r["power"])
        torque.append(r["torque"])
        fills.append(info["fill"])
        n = info["n_balls"]
        print(f"  A = {aspect}, n = {sharpness}, set {i}: {n} bodies, fill {info['fill']:.3f}, power {r['power']:.1f} W/m, "
              f"torque {r['torque']:.2f} N m/m  ({time.perf_counter() - t0:.0f} s)", flush=True)
        if i == 0:
            snapshot(r["state"], out / f"mill_A{aspect:g}_n{sharpness:g}.png", f"mill at N = {100 * args.speed:.0f} %, "
                     f"A = {aspect:g}, n = {sharpness:g}")
    return {"aspect": aspect, "sharpness": sharpness, "bodies": n, "fill": float(np.mean(fills)),
            "power": mean_sem(power), "torque": mean_sem(torque), "members": power}


def tumbler_case(aspect, sharpness, args, out, t0) -> dict:
    tum = tb.Tumbler.scaled(aspect=aspect, sharpness=sharpness, mu=args.mu, eps=args.eps, revolutions=args.revolutions)
    runs = []
    for i in range(args.members):
        bed, cfg = tb.prepare(tum, jax.random.PRNGKey(i))
        r = tb.simulate(tum, bed, cfg)
        runs.append(r)
        print(f"  A = {aspect}, n = {sharpness}, set {i}: {int(bed.n)} bodies, gamma {r['fit']['gamma']:.3f} /rev, "
              f"T {r['fit']['period']:.3f} rev  ({time.perf_counter() - t0:.0f} s)", flush=True)
    t = runs[0]["t"]
    signal = np.mean([r["records"]["centroid"] for r in runs], axis=0)
    fit = {k: float(v) for k, v in fits.fit_decaying_sinusoid(t, signal, steps=60).items()}
    return {"aspect": aspect, "sharpness": sharpness, "bodies": tum.n_discs, "fit_of_mean": fit,
            "gamma": mean_sem([r["fit"]["gamma"] for r in runs]), "period": mean_sem([r["fit"]["period"] for r in runs]),
            "t": t.tolist(), "mean_signal": signal.tolist(),
            "mixing": np.mean([r["records"]["mixing"] for r in runs], axis=0).tolist()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("flow", choices=["mill", "tumbler"])
    ap.add_argument("--shapes", nargs="+", default=None, help="A,n pairs (default: mill 1,2 1,5 0.5,2 0.5,5; tumbler 1,2 1,8)")
    ap.add_argument("--members", type=int, default=2, help="particle sets per shape")
    ap.add_argument("--speed", type=float, default=0.8, help="mill: fraction of the critical speed")
    ap.add_argument("--spin-up", type=float, default=1.0, help="mill: revolutions before measuring")
    ap.add_argument("--measure", type=float, default=1.5, help="mill: revolutions measured")
    ap.add_argument("--mu", type=float, default=1.0, help="tumbler: friction (discs slump below 1)")
    ap.add_argument("--eps", type=float, default=0.5, help="tumbler: restitution")
    ap.add_argument("--revolutions", type=float, default=2.0, help="tumbler: revolutions per run")
    ap.add_argument("--out", default="results/shape_flows")
    args = ap.parse_args(argv)
    default = ["1,2", "1,5", "0.5,2", "0.5,5"] if args.flow == "mill" else ["1,2", "1,8"]
    shapes = [tuple(float(v) for v in s.split(",")) for s in (args.shapes or default)]
    for s in shapes:  # the shape's range checks before any run
        (bm.BallMill.scaled if args.flow == "mill" else tb.Tumbler.scaled)(aspect=s[0], sharpness=s[1])
    out = pathlib.Path(args.out)
    case = mill_case if args.flow == "mill" else tumbler_case
    setup = dataclasses.asdict(bm.BallMill.scaled() if args.flow == "mill" else tb.Tumbler.scaled(mu=args.mu, eps=args.eps))
    report = {"flow": args.flow, "setup": setup, "args": vars(args), "cases": []}
    t0 = time.perf_counter()
    for aspect, sharpness in shapes:
        report["cases"].append(case(aspect, sharpness, args, out, t0))
        report["wall_s"] = time.perf_counter() - t0
        write_json(out / f"{args.flow}.json", report)
    print_table(report)
    if args.flow == "tumbler":
        series = {f"A = {c['aspect']:g}, n = {c['sharpness']:g}": c["mean_signal"] for c in report["cases"]}
        fig = plot.plot_series(report["cases"][0]["t"], series, xlabel="revolutions", ylabel="(x_1 - x_0) / R",
                               title=f"tumbler 10 cm, mu = {args.mu:g}: centroid difference, mean of {args.members} sets")
        plot.save(fig, out / "tumbler.png")


def print_table(report: dict) -> None:
    if report["flow"] == "mill":
        print(f"{'A':>4} {'n':>4} | {'bodies':>6} | {'fill':>5} | {'power [W/m]':>16} | {'torque [N m/m]':>16}")
        for c in report["cases"]:
            print(f"{c['aspect']:4.1f} {c['sharpness']:4.0f} | {c['bodies']:6d} | {c['fill']:5.3f} | "
                  f"{c['power'][0]:8.1f} +- {c['power'][1]:4.1f} | {c['torque'][0]:8.2f} +- {c['torque'][1]:4.2f}")
        return
    print(f"{'A':>4} {'n':>4} | {'bodies':>6} | {'gamma fit [1/rev]':>17} | {'T fit [rev]':>11} | "
          f"{'gamma members':>15} | {'T members':>15}")
    for c in report["cases"]:
        f = c["fit_of_mean"]
        print(f"{c['aspect']:4.1f} {c['sharpness']:4.0f} | {c['bodies']:6d} | {f['gamma']:17.3f} | {f['period']:11.3f} | "
              f"{c['gamma'][0]:7.3f} +- {c['gamma'][1]:5.3f} | {c['period'][0]:7.3f} +- {c['period'][1]:5.3f}")


if __name__ == "__main__":
    main()
