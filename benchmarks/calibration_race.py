"""The calibration race: derivative-driven against gradient-free methods on one loss.

The shear tester at the quick job's size (120 discs, a 20 mm chamber, 0.4 mm of shear per
load state, 400/300/200/100 N); a reference made from ``--reference-members`` particle sets
that the fits never see (keys 1000...) at a known truth (mu = mu_wall = 0.7, eps = 0.5, the
tester's kn); every method minimises the same chi-square of the same ``--members`` samples
(keys 0...) with the same fixed scale, in the same box, from the same starts, under a budget
of simulator runs (a forward run of one member is one run; a tangent evaluation counts
1 + P runs per member). Fitted parameters: 1 (mu, mu_wall tied to it), 2 (mu, mu_wall),
4 (mu, mu_wall, eps, kn).

"Reached": the best-so-far estimate lies within the statistical resolution of the truth, its
Mahalanobis distance under the 95 % chi-square quantile for P parameters, with the sandwich
covariance of the estimate at the truth (finite-difference Jacobian of these samples, the
samples' and the reference's correlated errors: ``calibration.fit``). Reported per method:
how many of the starts reach it, the median and range of the simulator runs and wall time to
reach it, and where each ends after the budget.

    python benchmarks/calibration_race.py                       # 1, 2, 4 parameters, 3 starts: ~80 min on 2 cores
    python benchmarks/calibration_race.py --params 1 --starts 1 --budget 8 --methods nelder-mead   # a smoke run

Writes ``--out``/race.json (after every method's run) and race.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import pathlib
import platform
import time
from typing import Optional

import jax
import numpy as np
from scipy.stats import chi2 as chi2_dist

from calibration import fit as fitting
from calibration import optimizers as opt
from calibration.job import JobSettings
from calibration.reference import ReferenceData
from calibration.shear import ShearModel
from calibration.transforms import ParameterSpace
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json

PARAMS = {1: ("mu",), 2: ("mu", "mu_wall"), 4: ("mu", "mu_wall", "eps", "kn")}
BOX = {"mu": (0.2, 1.6), "mu_wall": (0.2, 1.6), "eps": (0.1, 0.95), "kn": (0.25, 4.0)}  # kn: x tester.kn
STARTS = {"mu": (0.35, 1.3), "mu_wall": (0.35, 1.3), "eps": (0.2, 0.85), "kn": (0.4, 2.5)}


def physical_box(table, tester) -> dict:
    return {n: (lo * tester.kn, hi * tester.kn) if n == "kn" else (lo, hi) for n, (lo, hi) in table.items()}


def starts_for(names, tester, n: int, seed: int) -> list:
    """n starts drawn uniformly (kn log-uniformly) from the start box, the same for every method."""
    rng = np.random.default_rng(seed)
    box = physical_box(STARTS, tester)
    out = []
    for _ in range(n):
        s = {}
        for name in PARAMS[4]:
            lo, hi = box[name]
            s[name] = float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) if name == "kn" else float(rng.uniform(lo, hi))
        out.append({k: s[k] for k in names})
    return out


def make_reference(tester, truth, members: int, first_key: int) -> ReferenceData:
    """The truth's mean nu and its standard error over held-out particle sets."""
    space = ParameterSpace.of(["mu"])
    model = ShearModel(tester, [jax.random.key(first_key + i) for i in range(members)], space,
                       fixed={k: v for k, v in truth.items() if k != "mu"})
    ev = model.predict(space.to_unconstrained({"mu": truth["mu"]}))
    return ReferenceData(loads=tuple(tester.loads), nu=ev.mean, sigma=ev.sem,
                         meta={"source": f"dem-jax quick tester at {truth}, keys {first_key}..{first_key + members - 1}"})


LEVELS = (0.95, 0.5)  # targets: the estimate inside the truth's 95 % and 50 % resolution ellipsoids
LOSS_LEVEL = 0.5  # and the loss within 1/2 chi2_P(0.5) of the lowest any method found


def _first(values, ok) -> Optional[int]:
    hit = np.flatnonzero(ok)
    return int(hit[0]) if hit.size else None


def summarise(case: dict) -> dict:
    """Per target and method: starts that reach it, runs and wall time to reach it, and the
    final Mahalanobis^2 after the budget. Targets: the best-so-far estimate inside the
    truth's resolution ellipsoid at each of LEVELS ("truth 95 %", "truth 50 %"), and its loss
    within 1/2 chi2_P(LOSS_LEVEL) of the lowest loss any method found on this loss ("loss
    minimum": for a quadratic loss whose weights match the errors, the estimate inside the
    50 % ellipsoid of the resolution about the loss's own minimum, which is where the samples
    put the answer)."""
    p = len(case["names"])
    best_loss = min(min(tr["loss"]) for runs in case["traces"].values() for tr in runs)
    targets = {f"truth {100 * lv:.0f} %": ("d2", float(chi2_dist.ppf(lv, p))) for lv in LEVELS}
    targets["loss minimum"] = ("loss", best_loss + 0.5 * float(chi2_dist.ppf(LOSS_LEVEL, p)))
    table = {"best_loss": best_loss}
    for label, (kind, threshold) in targets.items():
        rows = {}
        for name, runs in case["traces"].items():
            reach_runs, reach_wall = [], []
            for tr in runs:
                values = (np.asarray(tr["best_mahalanobis2"]) if kind == "d2"
                          else np.minimum.accumulate(np.asarray(tr["loss"])))
                k = _first(values, values <= threshold)
                if k is not None:
                    reach_runs.append(tr["runs"][k])
                    reach_wall.append(tr["wall"][k])
            rows[name] = {"reached": len(reach_runs), "starts": len(runs), "runs_to_target": reach_runs,
                          "wall_to_target_s": reach_wall,
                          "final_mahalanobis2": [tr["best_mahalanobis2"][-1] for tr in runs],
                          "final_loss": [min(tr["loss"]) for tr in runs], "total_runs": [tr["runs"][-1] for tr in runs]}
        table[label] = {"kind": kind, "threshold": threshold, "methods": rows}
    return table


def report(case: dict) -> str:
    """The case's table as markdown: per method and target, reached / starts and the median
    (range) of the runs to reach it; the final Mahalanobis^2 and loss (median, range)."""
    summary = case["summary"]
    labels = [k for k in summary if k != "best_loss"]
    lines = ["| method | " + " | ".join(f"{k}: reached, runs (median, range)" for k in labels)
             + " | Mahalanobis^2 after the budget | loss after the budget |", "|---" * (len(labels) + 3) + "|"]
    for name in case["traces"]:
        cells = []
        for k in labels:
            row = summary[k]["methods"][name]
            r = row["runs_to_target"]
            cells.append(f"{row['reached']}/{row['starts']}" + (f", {np.median(r):.0f} ({min(r)}-{max(r)})" if r else ""))
        row = summary[labels[0]]["methods"][name]
        d2, loss = row["final_mahalanobis2"], row["final_loss"]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {np.median(d2):.2g} ({min(d2):.2g}-{max(d2):.2g}) | "
                     f"{np.median(loss):.3g} ({min(loss):.3g}-{max(loss):.3g}) |")
    return "\n".join(lines)


def figure(results: dict, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(results["cases"].values())
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 4), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for k, (name, runs) in enumerate(case["traces"].items()):
            for j, tr in enumerate(runs):
                ax.step(tr["runs"], np.maximum(tr["best_mahalanobis2"], 1e-3), where="post", color=f"C{k}",
                        alpha=0.8, label=name if j == 0 else None)
        for lv, ls in zip(LEVELS, ("--", ":")):
            ax.axhline(case["summary"][f"truth {100 * lv:.0f} %"]["threshold"], color="k", ls=ls, lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("simulator runs")
        ax.set_ylabel("Mahalanobis distance^2 of the best-so-far estimate")
        ax.set_title(f"{len(case['names'])} parameter(s): {', '.join(case['names'])}")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", type=int, nargs="+", default=[1, 2, 4], choices=sorted(PARAMS))
    ap.add_argument("--starts", type=int, default=3, help="starts per method (the same for every method)")
    ap.add_argument("--members", type=int, default=4, help="samples in the loss")
    ap.add_argument("--reference-members", type=int, default=32)
    ap.add_argument("--budget", type=int, nargs="+", default=None,
                    help="budget per --params entry, in forward evaluations of the ensemble (default 25, 50, 80 "
                         "for 1, 2, 4 parameters)")
    ap.add_argument("--methods", nargs="+", default=list(opt.METHODS), choices=list(opt.METHODS), metavar="METHOD")
    ap.add_argument("--seed", type=int, default=0, help="seed of the starts and the stochastic methods")
    ap.add_argument("--out", default="results/calibration_race")
    ap.add_argument("--summarise", metavar="RACE_JSON", nargs="+",
                    help="print the tables and draw the figure of finished races (their cases merged)")
    args = ap.parse_args()
    if args.summarise:
        import json

        paths = [pathlib.Path(p) for p in args.summarise]
        results = json.loads(paths[0].read_text())
        for path in paths[1:]:
            results["cases"].update(json.loads(path.read_text())["cases"])
        results["cases"] = dict(sorted(results["cases"].items(), key=lambda kv: int(kv[0])))
        path = paths[0]
        for p, case in results["cases"].items():
            case["summary"] = summarise(case)
            print(f"\n{p} parameter(s) {case['names']}, 1-sigma resolution "
                  + ", ".join(f"{n} {s:.3g}" for n, s in zip(case["names"], case["sigma_physical"])))
            print(report(case))
        figure(results, path.with_suffix(".png"))
        return
    budgets = dict(zip(args.params, args.budget)) if args.budget else {1: 25, 2: 50, 4: 80}
    if args.budget and len(args.budget) != len(args.params):
        ap.error(f"--budget: give one per --params ({len(args.params)}), got {len(args.budget)}")
    if args.members < 2 or args.reference_members < 2 or args.starts < 1:
        ap.error("--members and --reference-members need at least 2, --starts at least 1")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    use_cpu_cores()

    t_start = time.perf_counter()
    tester = JobSettings.quick().setup
    truth = {"mu": 0.7, "mu_wall": 0.7, "eps": 0.5, "kn": tester.kn}
    ref = make_reference(tester, truth, args.reference_members, first_key=1000)
    print(f"reference: {args.reference_members} held-out sets at {truth}: nu = {np.round(ref.values, 4)}, "
          f"sigma = {np.round(ref.sigma, 4)} ({time.perf_counter() - t_start:.0f} s)", flush=True)
    results = {"machine": platform.processor() or platform.machine(), "cores": os.cpu_count(), "truth": truth, "members": args.members,
               "reference": {"nu": ref.values.tolist(), "sigma": ref.sigma.tolist(), "members": args.reference_members},
               "tester": {k: v for k, v in dataclasses.asdict(tester).items() if isinstance(v, (int, float, str, tuple))},
               "cases": {}}
    keys = [jax.random.key(i) for i in range(args.members)]
    base = None
    for p in args.params:
        names = PARAMS[p]
        space = ParameterSpace.of(names)
        fixed = {k: v for k, v in truth.items() if k not in names and not (p == 1 and k == "mu_wall")}
        model = (ShearModel(tester, keys, space, fixed=fixed) if base is None else base.with_space(space, fixed))
        base = model
        u_true = space.to_unconstrained({n: truth[n] for n in names})
        box = physical_box(BOX, tester)
        lo = space.to_unconstrained({n: box[n][0] for n in names})
        hi = space.to_unconstrained({n: box[n][1] for n in names})
        ev_true = model.predict(u_true)
        model.evaluate(u_true)  # compile the tangents outside the timings
        scale = fitting.scale_of(ev_true, ref)
        sec = fitting.secant(model, u_true, 0.15)
        cov = fitting.sandwich_covariance(sec.jac, scale, fitting.error_covariance(ev_true.outcomes, ref.sigma))
        threshold = float(chi2_dist.ppf(LEVELS[0], p))
        sigma_phys = np.sqrt(np.diag(cov)) * space.jacobian_diag(u_true)
        print(f"\n{p} parameter(s) {names}: resolution (1 sigma) at the truth "
              + ", ".join(f"{n} {s:.3g}" for n, s in zip(names, sigma_phys))
              + f"; target Mahalanobis^2 <= {threshold:.2f}; loss at the truth "
              f"{fitting.chi2(ev_true.mean, ref, scale)[0]:.2f}; budget {budgets[p]} evaluations "
              f"({budgets[p] * args.members} runs)", flush=True)
        starts = starts_for(names, tester, args.starts, args.seed)
        case = {"names": list(names), "u_true": u_true.tolist(), "covariance_u": cov.tolist(),
                "sigma_physical": sigma_phys.tolist(), "starts": starts,
                "budget_runs": budgets[p] * args.members, "traces": {}}
        results["cases"][str(p)] = case
        for name in args.methods:
            for j, s in enumerate(starts):
                obj = opt.Objective(model, ref, scale, lo, hi, budgets[p] * args.members, name)
                tr = opt.METHODS[name](obj, space.to_unconstrained(s), seed=args.seed + j)
                best = tr.best_so_far()
                u_best = tr.u[best[-1]]
                d2 = [opt.mahalanobis2(tr.u[i], u_true, cov) for i in best]
                case["traces"].setdefault(name, []).append({
                    "runs": tr.runs, "wall": tr.wall, "loss": tr.loss, "u": [list(map(float, u)) for u in tr.u],
                    "best_mahalanobis2": d2, "final": {k: float(v) for k, v in space.to_physical(u_best).items()},
                    "stop_reason": tr.stop_reason})
                print(f"  {name:34s} start {j}: {tr.runs[-1]:4d} runs {tr.wall[-1]:6.0f} s, final "
                      + ", ".join(f"{k} {float(v):.3g}" for k, v in space.to_physical(u_best).items())
                      + f" (Mahalanobis^2 {d2[-1]:.2f}); {tr.stop_reason}", flush=True)
                write_json(out / "race.json", results)
        case["summary"] = summarise(case)
        print(report(case), flush=True)
        write_json(out / "race.json", results)
    results["wall_s"] = time.perf_counter() - t_start
    write_json(out / "race.json", results)
    figure(results, out / "race.png")
    print(f"\nwall {results['wall_s'] / 60:.1f} min; wrote {out}/race.json, race.png")


if __name__ == "__main__":
    main()
