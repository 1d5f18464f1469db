"""The seed's vibration segregation (section 7, Figs 16-17): size segregation of 8 cm discs
from 2 cm ones (80 s), density segregation of 3 cm discs of 3600 and 1600 kg/m^3 (55 s), the
segregation index and the signed separation against time, and the segregation rate over a
sweep of the shaking's amplitude and frequency (with its finite-difference slopes, the beds
shared by every setting: common random numbers).

    python experiments/vibration_segregation.py --case size --members 2      # ~35 min on 2 cores
    python experiments/vibration_segregation.py --case density --members 2   # ~15 min
    python experiments/vibration_segregation.py --case density --sweep --duration 10
    python experiments/vibration_segregation.py --case density --derivative --amplitude 0.015 --duration 10
    python experiments/vibration_segregation.py --case size --duration 2     # a quick check

Writes results/vibration_segregation/{<case>.json, <case>_series.npz, <case>_snapshots.png,
<case>_index.png}, with --sweep {<case>_sweep.json, <case>_sweep_series.npz, <case>_sweep.png}, with
--derivative <case>_derivative_<duration>_<estimators>.json. Scalings:
dem_jax/scenarios/vibration_segregation.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import time

import jax
import numpy as np

from calibration import estimators as est
from calibration.transforms import LOG, Parameter, ParameterSpace
from dem_jax import plot
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import vibration_segregation as V

SEED = {"size": "by t = 80 s the large particles clearly occupy the upper part",
        "density": "after 55 s a clear concentration of heavy particles towards the bottom, light ones towards the top"}


def mean_sem(x):
    x = np.asarray(x, float)
    return float(x.mean()), (float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan"))


def snapshots(box: V.ShakenBox, bed, final, out: pathlib.Path, t_end: float) -> None:
    plt = plot._plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    walls, _ = V.shaken_walls(box)
    for ax, p, title in ((axes[0], bed, "initial"), (axes[1], final, f"after {t_end:.0f} s")):
        pos = np.asarray(p.pos)
        plot.plot_snapshot(pos, np.asarray(p.radius), walls=walls, ax=ax, title=title)
        ax.collections[0].set_facecolor(np.where(np.asarray(p.material) == 0, "0.3", "0.8"))
    plot.save(fig, out / f"{box.kind}_snapshots.png")


def case_box(args) -> V.ShakenBox:
    """The case's box at --amplitude, --frequency (and --duration where given)."""
    make = V.ShakenBox.size_case if args.case == "size" else V.ShakenBox.density_case
    kw = {} if args.duration is None else {"duration": args.duration}
    return make(amplitude=args.amplitude, frequency=args.frequency, **kw)


def one_case(args, out: pathlib.Path) -> None:
    box = case_box(args)
    t0 = time.perf_counter()
    beds = [V.prepare(box, jax.random.key(k)) for k in range(args.members)]
    t_prep = time.perf_counter() - t0
    res = V.simulate(box, beds, progress=True, keep_final=True)
    t_run = time.perf_counter() - t0 - t_prep
    t, sep, index = res["t"], res["separation"][0], res["index"][0]
    rates = [V.separation_rate(t, s) for s in sep]
    report = {"seed": SEED[box.kind], "box": dataclasses.asdict(box), "counts": box.counts, "gamma": box.gamma,
              "members": args.members, "times_s": {"prepare": t_prep, "run": t_run}}
    report["rate"], report["rate_sem"] = mean_sem(rates)
    for name, series in (("separation", sep), ("index", index)):
        report[name] = {"start": mean_sem(series[:, 0]), "end": mean_sem(series[:, -5:].mean(axis=1)),
                        "quarters": [mean_sem(series[:, min(len(t) - 1, int(q * len(t)))]) for q in (0.25, 0.5, 0.75)]}
    print({k: v for k, v in report.items() if k not in ("box", "seed")}, flush=True)
    write_json(out / f"{box.kind}.json", report)
    np.savez_compressed(out / f"{box.kind}_series.npz", t=t, separation=sep, index=index)
    fig = plot.plot_curves(t, {"segregation index": (index.mean(0), None, "-"),
                               "separation (y_a - y_b) / H": (sep.mean(0), None, "-")},
                           xlabel="t [s]", title=f"{box.kind} segregation, mean of {args.members} beds")
    plot.save(fig, out / f"{box.kind}_index.png")
    snapshots(box, beds[0], res["final"][0], out, float(t[-1]))


def sweep(args, out: pathlib.Path) -> None:
    A0, f0 = args.amplitude, args.frequency
    dA, df = 0.25 * A0, 0.2 * f0
    settings = [(A0, f0), (A0 - dA, f0), (A0 + dA, f0), (A0, f0 - df), (A0, f0 + df)]
    box = case_box(args)
    box = dataclasses.replace(box, height=box.bed_height + max(
        dataclasses.replace(box, amplitude=A, frequency=f).throw for A, f in settings))
    beds = [V.prepare(box, jax.random.key(k)) for k in range(args.members)]
    t0 = time.perf_counter()
    res = V.simulate(box, beds, settings=settings, progress=True)
    rates = np.array([[V.separation_rate(res["t"], s) for s in per_setting] for per_setting in res["separation"]])
    rows = [{"amplitude": A, "frequency": f, "gamma": dataclasses.replace(box, amplitude=A, frequency=f).gamma,
             "rate": mean_sem(r)[0], "rate_sem": mean_sem(r)[1]} for (A, f), r in zip(settings, rates)]
    # central differences over the common beds: the paired differences give the standard errors
    d_amp = (rates[2] - rates[1]) / (2 * dA)
    d_freq = (rates[4] - rates[3]) / (2 * df)
    report = {"box": dataclasses.asdict(box), "rows": rows, "members": args.members,
              "d_rate_d_amplitude": mean_sem(d_amp), "d_rate_d_frequency": mean_sem(d_freq),
              "run_s": time.perf_counter() - t0}
    print(report["rows"], report["d_rate_d_amplitude"], report["d_rate_d_frequency"], flush=True)
    write_json(out / f"{box.kind}_sweep.json", report)
    np.savez_compressed(out / f"{box.kind}_sweep_series.npz", t=res["t"], separation=res["separation"],
                        index=res["index"], settings=res["settings"])
    fig = plot.plot_curves([r["gamma"] for r in rows], {"rate": ([r["rate"] for r in rows],
                                                                 [r["rate_sem"] for r in rows], "o")},
                           xlabel="Gamma = A (2 pi f)^2 / g", ylabel="segregation rate [1/s]",
                           title=f"{box.kind}: rate over the (A, f) cross around A = {A0} m, f = {f0} Hz")
    plot.save(fig, out / f"{box.kind}_sweep.png")


SHAKING = ParameterSpace((Parameter("amplitude", LOG, 0.0, math.inf), Parameter("frequency", LOG, 0.0, math.inf)))


def derivative(args, out: pathlib.Path) -> None:
    """d rate / d (A, f) at one setting by the estimators of calibration.estimators on the same
    beds: central differences, Gaussian smoothing and its local regression, forward tangents."""
    box = case_box(args)
    rel = max(args.rel_step, est.CLIP * args.rel_sigma)
    far = dataclasses.replace(box, amplitude=box.amplitude * (1 + rel), frequency=box.frequency * (1 + rel))
    box = dataclasses.replace(box, height=box.bed_height + far.throw)
    beds = [V.prepare(box, jax.random.key(k)) for k in range(args.members)]
    outcome, members = V.rate_outcome(box, beds, reach=(far.amplitude - box.amplitude, far.frequency - box.frequency))
    theta = {"amplitude": box.amplitude, "frequency": box.frequency}
    estimates = []
    if "differences" in args.estimators:
        estimates.append(est.finite_differences(outcome, SHAKING, theta, members, rel_step=args.rel_step))
    if "smoothing" in args.estimators:
        estimates += est.smoothed_both(outcome, SHAKING, theta, members, perturbations=args.perturbations,
                                       rel_sigma=args.rel_sigma)
    if "tangent" in args.estimators:
        estimates.append(est.tangent(outcome, SHAKING, theta, members))
    rows = [{"method": e.method, "rate": None if e.mean is None else float(e.mean[0]),
             "d_rate_d_amplitude": float(e.jacobian[0, 0]), "d_rate_d_amplitude_sem": float(e.stderr[0, 0]),
             "d_rate_d_frequency": float(e.jacobian[0, 1]), "d_rate_d_frequency_sem": float(e.stderr[0, 1]),
             "runs_per_member": e.runs, "seconds": e.seconds} for e in estimates if e is not None]
    for r in rows:
        print(f"{r['method']:45s} d rate/dA {r['d_rate_d_amplitude']:+.4g} +- {r['d_rate_d_amplitude_sem']:.2g} "
              f"1/(s m), d rate/df {r['d_rate_d_frequency']:+.4g} +- {r['d_rate_d_frequency_sem']:.2g} 1/(s Hz), "
              f"{r['runs_per_member']:g} runs per bed, {r['seconds']:.0f} s", flush=True)
    name = f"{box.kind}_derivative_{box.duration:g}s_{'_'.join(args.estimators)}.json"
    write_json(out / name, {"box": dataclasses.asdict(box), "gamma": box.gamma, "members": args.members, "rows": rows})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=V.KINDS, default="size")
    ap.add_argument("--members", type=int, default=2, help="independent beds (standard errors from 2 on)")
    ap.add_argument("--duration", type=float, default=None, help="[s] of shaking (default the seed's 80 / 55)")
    ap.add_argument("--sweep", action="store_true", help="the rate over a cross of amplitudes and frequencies")
    ap.add_argument("--amplitude", type=float, default=0.02, help="[m] the shaking's amplitude (of a sweep: its centre)")
    ap.add_argument("--frequency", type=float, default=5.0, help="[Hz] the shaking's frequency (of a sweep: its centre)")
    ap.add_argument("--derivative", action="store_true",
                    help="d rate / d (A, f) at --amplitude, --frequency by central differences and by smoothing")
    ap.add_argument("--rel-step", type=float, default=0.1, help="--derivative: central differences' relative step")
    ap.add_argument("--rel-sigma", type=float, default=0.1, help="--derivative: smoothing's relative sigma")
    ap.add_argument("--perturbations", type=int, default=4, help="--derivative: smoothing's antithetic pairs K")
    ap.add_argument("--estimators", nargs="+", choices=("differences", "smoothing", "tangent"),
                    default=["differences", "smoothing"], help="--derivative: which estimators")
    ap.add_argument("--out", default="results/vibration_segregation")
    args = ap.parse_args()
    use_cpu_cores()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (derivative if args.derivative else sweep if args.sweep else one_case)(args, out)


if __name__ == "__main__":
    main()
