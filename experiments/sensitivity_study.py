"""Sensitivity studies with calibration.sensitivity: normalised sensitivities
d ln y / d ln theta with 95 % Student-t bands over an ensemble of particle sets.

    python experiments/sensitivity_study.py mill --members 6   # power vs speed (seed Fig. 6a), 18 min
    python experiments/sensitivity_study.py tumbler            # gamma and T vs mu (seed Fig. 22a), 13 min
    python experiments/sensitivity_study.py mill --speeds 0.8 --members 2   # a quick look

Each member's sensitivity is a central difference theta (1 +- h) on the same particle set
(common random numbers); h = 0.3 by default, a secant over +-30 %, because the runs are
chaotic and a small step drowns in their noise (the mill's power moves by a few per cent over
the seed's whole eps range). Writes results/sensitivity/{mill,tumbler}.json (after every
point) and one figure per outcome. (Times measured on 2 cores shared with another study.)

Scalings, stated with the results:
- mill: a 0.25 m mill (the seed's 5 m / 20) with the seed's ball sizes / 10 (20, 10, 7.5 mm;
  5 / 47.5 / 47.5 % by number), 23 lifters of 5 x 7.5 mm, 50 % fill, about 270 balls; the
  critical speed of the small mill (19.5 rpm x sqrt(20)); kn / 20 so that overlaps stay the
  same fraction of a ball; 1 revolution of spin-up, 1.5 measured.
- tumbler: Tumbler.scaled() (10 cm drum, the seed's discs and Froude number), 2 revolutions.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import time

import jax

from calibration.sensitivity import normalised_sensitivities, plot_sensitivities
from dem_jax import plot
from dem_jax.io import write_json
from dem_jax.scenarios import ball_mill as bm
from dem_jax.scenarios import tumbler as tb


def summary(res) -> dict:
    return {"point": res.point, "names": list(res.names), "members": res.members.tolist(),
            "mean": [s.mean for s in res.summaries], "lo": [s.lo for s in res.summaries], "hi": [s.hi for s in res.summaries]}


def mill_study(args, out: pathlib.Path, t0: float) -> None:
    mill = bm.BallMill.scaled()
    beds = [bm.prepare(mill, jax.random.PRNGKey(i))[0] for i in range(args.members)]
    cfgs = {i: bm.config(mill, b) for i, b in enumerate(beds)}
    print(f"{args.members} charges of {beds[0].n} balls in a {mill.diameter} m mill, critical {mill.critical_rpm:.1f} rpm "
          f"({time.perf_counter() - t0:.0f} s)", flush=True)

    def outcome(p, i):
        r = bm.power_draw(mill, beds[i], p["speed"], bm.mill_params(mill, mu=p["mu"], eps=p["eps"]), cfgs[i])
        cfgs[i] = r["config"]  # keep the grown capacities (no recompiles)
        return {"power": r["power"]}

    report = {"mill": dataclasses.asdict(mill), "members": args.members, "h": args.h, "points": []}
    results = []
    for speed in args.speeds:
        res = normalised_sensitivities(outcome, {"mu": mill.mu, "eps": mill.eps, "speed": speed}, range(args.members),
                                       h=args.h, names=("mu", "eps"))["power"]
        results.append(res)
        report["points"].append(summary(res))
        write_json(out / "mill.json", report)
        print(res.table(), f"({time.perf_counter() - t0:.0f} s)", flush=True)
    fig = plot_sensitivities(results, "speed", title=f"{mill.diameter} m mill, power: d ln P / d ln theta, "
                                                      f"M = {args.members}, h = {args.h}")
    plot.save(fig, out / "mill.png")


def tumbler_study(args, out: pathlib.Path, t0: float) -> None:
    tum = tb.Tumbler.scaled(revolutions=args.revolutions)
    prepared = [tb.prepare(tum, jax.random.PRNGKey(i)) for i in range(args.members)]
    beds, cfgs = [b for b, _ in prepared], {i: c for i, (_, c) in enumerate(prepared)}
    print(f"{args.members} beds of {tum.n_discs} discs, {tum.diameter} m drum at {tum.rpm:.2f} rpm "
          f"({time.perf_counter() - t0:.0f} s)", flush=True)

    def outcome(p, i):
        r = tb.simulate(tum, beds[i], cfgs[i], tb.tumbler_params(tum, mu=p["mu"], eps=p["eps"]))
        cfgs[i] = r["config"]
        return {"gamma": r["fit"]["gamma"], "period": r["fit"]["period"]}

    report = {"tumbler": dataclasses.asdict(tum), "members": args.members, "h": args.h, "points": []}
    results = {"gamma": [], "period": []}
    for mu in args.mus:
        res = normalised_sensitivities(outcome, {"mu": mu, "eps": tum.eps}, range(args.members), h=args.h, names=args.names)
        point = {}
        for key, r in res.items():
            results[key].append(r)
            point[key] = summary(r)
            print(key, r.table(), flush=True)
        report["points"].append(point)
        write_json(out / "tumbler.json", report)
        print(f"({time.perf_counter() - t0:.0f} s)", flush=True)
    for key, rs in results.items():
        fig = plot_sensitivities(rs, "mu", title=f"tumbler {tum.diameter * 100:.0f} cm, {key}: d ln y / d ln theta, "
                                                 f"M = {args.members}, h = {args.h}")
        plot.save(fig, out / f"tumbler_{key}.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("case", choices=["mill", "tumbler"])
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--h", type=float, default=0.3, help="relative step: theta (1 +- h)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.6, 0.8, 1.0, 1.2], help="mill: fractions of critical")
    ap.add_argument("--mus", type=float, nargs="+", default=[1.0, 1.5], help="tumbler: operating points in mu")
    ap.add_argument("--names", nargs="+", default=["mu"], choices=["mu", "eps"], help="tumbler: parameters")
    ap.add_argument("--revolutions", type=float, default=2.0, help="tumbler: revolutions per run")
    ap.add_argument("--out", default="results/sensitivity")
    args = ap.parse_args()
    if args.members < 2:
        ap.error("--members must be at least 2 (the bands need a spread)")
    out = pathlib.Path(args.out)
    t0 = time.perf_counter()
    (mill_study if args.case == "mill" else tumbler_study)(args, out, t0)
    print(f"wrote {out} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
