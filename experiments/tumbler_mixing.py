"""The seed's tumbler (section 10) at a CPU scale: gamma and T from the centroid signal, their
derivatives with respect to mu and eps by forward-mode AD (finite gradient memory) checked
against central finite differences of the ensemble mean.

    python experiments/tumbler_mixing.py                     # M = 4 beds, mu = 1, ~50 min on 2 cores
    python experiments/tumbler_mixing.py --members 2 --revolutions 2 --memories 30
    python experiments/tumbler_mixing.py --reuse-fd --memories 10 30 100   # new AD rows only

Exact tangents grow like exp(t / 100 steps) in this drum (measured: x1e22 in 4 700 steps,
float64), so memories above ~100 steps overflow in float32; shorter ones see little of the
parameters' effect. The report compares every AD estimate with the ensemble finite differences.

Writes results/tumbler/{tumbler.json, centroid.png}. Scalings: dem_jax/scenarios/tumbler.py.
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
from dem_jax.scenarios import tumbler as tb


def mean_sem(x):
    x = np.asarray(x, float)
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def ensemble_fit(tum, beds, cfgs, **params):
    """Fit of the ensemble-mean centroid signal, and the per-member signals."""
    runs = [tb.simulate(tum, b, c, tb.tumbler_params(tum, **params)) for b, c in zip(beds, cfgs)]
    signal = np.mean([r["records"]["centroid"] for r in runs], axis=0)
    fit = fits.fit_decaying_sinusoid(runs[0]["t"], signal, steps=60)
    return {k: float(v) for k, v in fit.items()}, runs, signal


def reusable_fd(path, tumbler: dict, members: int, h: float):
    """The finite differences of an earlier report, if it was made with the same settings."""
    if not path.exists():
        raise SystemExit(f"--reuse-fd: no earlier report at {path}; run without --reuse-fd first")
    import json

    old = json.loads(path.read_text())
    same = old.get("tumbler") == tumbler and old.get("members") == members
    if not same or old.get("fd", {}).get("h") != h or "mu" not in old["fd"]:
        raise SystemExit(f"--reuse-fd: {path} was made with other settings (or has no finite differences); "
                         "run without --reuse-fd")
    return old["fd"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--revolutions", type=float, default=3.0)
    ap.add_argument("--diameter", type=float, default=0.1, help="[m] drum (the seed's is 0.3; scaled() keeps its Froude number)")
    ap.add_argument("--mu", type=float, default=1.0,
                    help="friction (default 1.0: at the seed's 0.75 our 2-D bed slumps and T is ill-determined)")
    ap.add_argument("--eps", type=float, default=0.5)
    ap.add_argument("--h", type=float, default=0.1, help="finite-difference step in mu and eps")
    ap.add_argument("--memories", nargs="*", default=["10", "30", "100"],
                    help="[steps] gradient memories of the AD estimates ('exact': none)")
    ap.add_argument("--reuse-fd", action="store_true",
                    help="take the finite differences from an earlier report in --out made with the same settings")
    ap.add_argument("--out", default="results/tumbler")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    tum = tb.Tumbler.scaled(diameter=args.diameter, revolutions=args.revolutions, mu=args.mu, eps=args.eps)
    earlier = reusable_fd(out / "tumbler.json", dataclasses.asdict(tum), args.members, args.h) if args.reuse_fd else None
    t0 = time.perf_counter()
    prepared = [tb.prepare(tum, jax.random.PRNGKey(i)) for i in range(args.members)]
    beds, cfgs = [b for b, _ in prepared], [c for _, c in prepared]
    print(f"{args.members} beds of {tum.n_discs} discs in a {tum.diameter * 100:.0f} cm drum at {tum.rpm:.2f} rpm "
          f"({time.perf_counter() - t0:.0f} s)")
    base, runs, signal = ensemble_fit(tum, beds, cfgs)
    cfgs = [r["config"] for r in runs]
    members = [r["fit"] for r in runs]
    report = {"tumbler": dataclasses.asdict(tum), "dt": tum.dt, "members": args.members, "fit_of_mean": base,
              "member_fits": members, "t": runs[0]["t"].tolist(), "mean_signal": signal.tolist(),
              "mixing": np.mean([r["records"]["mixing"] for r in runs], axis=0).tolist(),
              "seed": {"gamma": 0.7, "period": 0.61, "rigid_rotation_period": 0.25}}
    print(f"fit of the mean signal: gamma {base['gamma']:.3f} /rev, T {base['period']:.3f} rev (seed 0.7, 0.61); "
          f"members gamma {mean_sem([m['gamma'] for m in members])}, T {mean_sem([m['period'] for m in members])}  "
          f"({time.perf_counter() - t0:.0f} s)")
    write_json(out / "tumbler.json", report)
    fd = earlier or {}
    for name, value in (("mu", tum.mu), ("eps", tum.eps)) if earlier is None else ():
        up, runs_up, _ = ensemble_fit(tum, beds, cfgs, **{name: value + args.h})
        down, runs_down, _ = ensemble_fit(tum, beds, cfgs, **{name: value - args.h})
        fd[name] = {k: (up[k] - down[k]) / (2 * args.h) for k in ("gamma", "period")}
        # the same difference member by member (each bed's own fit): its spread is the FD's noise
        for k in ("gamma", "period"):
            fd[name][k + "_members"] = mean_sem([(u["fit"][k] - d["fit"][k]) / (2 * args.h) for u, d in zip(runs_up, runs_down)])
        print(f"FD d/d{name}: dgamma {fd[name]['gamma']:.3g} (members {fd[name]['gamma_members'][0]:.3g} +- "
              f"{fd[name]['gamma_members'][1]:.2g}), dT {fd[name]['period']:.3g} (members {fd[name]['period_members'][0]:.3g} "
              f"+- {fd[name]['period_members'][1]:.2g})  ({time.perf_counter() - t0:.0f} s)")
    report["fd"] = {"h": args.h, **fd}
    write_json(out / "tumbler.json", report)
    start = fits.initial_guess(runs[0]["t"], signal)
    report["ad"] = {}
    for memory in args.memories:
        mem = None if memory == "exact" else float(memory)
        jacs = [tb.outcome_jacobian(tum, b, c, gradient_memory=mem, start=start)[1] for b, c in zip(beds, cfgs)]
        ad = {k: {"dmu": mean_sem([j[k][0] for j in jacs]), "deps": mean_sem([j[k][1] for j in jacs])} for k in ("gamma", "period")}
        report["ad"][memory] = ad
        for k in ("gamma", "period"):
            line = ", ".join(f"d/d{n}: {ad[k]['d' + n][0]:.3g} +- {ad[k]['d' + n][1]:.2g} (FD {fd[n][k]:.3g})" for n in ("mu", "eps"))
            print(f"AD memory {memory}, {k}: {line}  ({time.perf_counter() - t0:.0f} s)")
        write_json(out / "tumbler.json", report)
    t = runs[0]["t"]
    model = np.asarray(fits.decaying_sinusoid(np.array([base["offset"], base["amplitude"], base["gamma"],
                                                        2 * np.pi / base["period"], base["phase"]]), t))
    fig = plot.plot_series(t, {"ensemble mean": signal, "fit": model, "mixing index": report["mixing"]},
                           xlabel="revolutions", ylabel="(x_1 - x_0) / R; mixing index",
                           title=f"tumbler {tum.diameter * 100:.0f} cm, {tum.rpm:.1f} rpm, M = {args.members}: "
                                 f"gamma {base['gamma']:.2f}/rev, T {base['period']:.2f} rev")
    plot.save(fig, out / "centroid.png")
    report["wall_s"] = time.perf_counter() - t0
    write_json(out / "tumbler.json", report)
    print(f"wrote {out} in {report['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
