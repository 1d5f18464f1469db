"""The seed's dragline (section 6, Figures 12-15): an ESCO bucket with 10-30 cm and mono-sized
20 cm overburden and an HP bucket with 10-30 cm, each a free body on drag, hoist and dump
ropes, over an ensemble of beds: drag and mass in the bucket against time, the drag
coefficient, peak drag, final spoil mass and the wear along the bucket beside the seed's, each
with its standard error; their derivatives with respect to mu and eps (central differences on
the same beds: tangents through 64 000 chaotic steps are useless, docs/derivatives.md); and the
bucket's sensitivity to its rigging.

    python experiments/dragline.py --derivatives            # 3 cases x 3 beds, d/d(mu, eps) of the ESCO case
    python experiments/dragline.py --cases esco --beds 1    # one case, one bed
    python experiments/dragline.py --cases esco --beds 1 --variants "slack hoist (1 m)"   # a rigging variant

Writes results/dragline/{dragline.json, drag_mass.png, snapshots.png, wear.png, rigging.png} (JSON
rewritten after every run, so an interrupted study keeps what it measured). Scalings, bucket
shapes and the rigging: dem_jax/scenarios/dragline.py.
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
from dem_jax.scenarios import dragline as dg

CASES = {  # the seed's three cases: (bucket, size range [m]) and its Figure 14 numbers
    "esco": (dict(bucket="esco", sizes=(0.1, 0.3)), dict(peak_drag=1.9, drag_coefficient=0.26, final_mass=2.25)),
    "esco_mono": (dict(bucket="esco", sizes=(0.2, 0.2)), dict(peak_drag=2.3, drag_coefficient=0.29, final_mass=2.4)),
    "hp": (dict(bucket="hp", sizes=(0.1, 0.3)), dict(peak_drag=1.6, drag_coefficient=0.17, final_mass=2.05)),
}
RIGGING = {  # changes to the ESCO 10-30 cm case's rigging
    "slack hoist (1 m)": dict(hoist_slack=1.0),
    "dump rope 0.3 m slack": dict(dump_slack=0.3),
    "hoist pays out for 0.85 x drag speed": dict(hoist_follow=0.85),
    "hoist pays out for 0.95 x drag speed": dict(hoist_follow=0.95),
}
SNAPSHOTS = (2.0, 5.0, 7.0, 9.0)  # [s] the seed's Figure 12 frames


HEADLINE = ("drag_coefficient", "peak_drag", "final_mass", "final_load", "max_pitch_deg", "peak_wear", "peak_wear_at")
DERIVATIVES = ("drag_coefficient", "peak_drag", "final_mass", "peak_wear")


def summary(out: dict) -> dict:
    row = {k: float(out[k]) for k in HEADLINE + ("wall_time",)}
    row["peak_dissipated_wear"] = out["wear"]["dissipated"]["peak"]
    row["max_mass"] = float(np.max(out["mass"]))
    row["mean_drag_tension"] = float(np.mean(out["tension"][:, 0][out["t"] < 6.0]))
    return row


def ensemble_stats(rows: list) -> dict:
    """{key: [mean, standard error]} over the beds (standard error NaN for one bed)."""
    out = {}
    for k in rows[0]:
        v = np.array([r[k] for r in rows], float)
        out[k] = [float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")]
    return out


def series(out: dict, every: int = 5) -> dict:
    return {"t": out["t"][::every].tolist(), "drag": out["drag"][::every].tolist(), "mass": out["mass"][::every].tolist(),
            "load": out["load"][::every].tolist(),
            "angle_deg": np.degrees(out["angle"][::every]).tolist(), "y": out["ref"][::every, 1].tolist()}


def figures(report: dict, snaps, walls, radius, out: pathlib.Path) -> None:
    plt = plot._plt()
    cases = report["cases"]
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    for name, c in cases.items():
        w = c["wear"]
        ax.plot(w["s"], w["impact"], lw=1.2, label=f"{name}: impacts (Finnie)")
    ax.set_yscale("log")
    ax.set_xlabel("distance from the lip tip along the bucket [m]")
    ax.set_ylabel("idealised wear [mm / 1000 h]")
    ax.set_title("smoothed, mean over the beds; x 0.1 (the seed's efficiency) for a real rate", fontsize=8)
    ax.legend(fontsize=7)
    plot.save(fig, out / "wear.png")
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.4), squeeze=False)
    for ax, (name, c) in zip(axes[0], cases.items()):
        s = c["series"]
        ax.plot(s["t"], s["drag"], color="k", lw=1, label="drag / W")
        ax.plot(s["t"], s["mass"], color="0.55", lw=1.5, label="mass in bucket / m")
        ax.plot(s["t"], s["load"], color="tab:blue", lw=0.8, alpha=0.7, label="load / W")
        ax.set_title(f"{name}: seed peak {c['seed']['peak_drag']}, M {c['seed']['final_mass']}", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    plot.save(fig, out / "drag_mass.png")
    if snaps:
        fig, axes = plt.subplots(len(snaps), 1, figsize=(9, 2.2 * len(snaps)), squeeze=False)
        for ax, sn in zip(axes[:, 0], snaps):
            plot.plot_snapshot(sn["pos"], radius, walls=walls, ax=ax, title=f"t = {sn['t']:.1f} s")
            ax.plot(sn["bucket"][:, 0], sn["bucket"][:, 1], color="r", lw=2)
            ax.set_xlim(-3, 26)
            ax.set_ylim(-0.5, 7)
        plot.save(fig, out / "snapshots.png")
    rig = report.get("rigging", {})
    if rig:
        fig, ax = plt.subplots(figsize=(6, 3.4))
        for name, r in {"base": cases.get("esco", {}), **rig}.items():
            if r:
                ax.plot(r["series"]["t"], r["series"]["mass"], lw=1, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("mass in bucket / m")
        ax.legend(fontsize=7)
        plot.save(fig, out / "rigging.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--beds", type=int, default=3, help="particle sets per case (keys seed, seed + 1, ...): mean +- SE")
    ap.add_argument("--variants", nargs="*", default=[], help="rigging variants of the ESCO case, one bed each: "
                    + "; ".join(RIGGING))
    ap.add_argument("--derivatives", action="store_true",
                    help="d(outcomes)/d(mu, eps) of the ESCO 10-30 cm case: central differences over the same beds")
    ap.add_argument("--rel-step", type=float, default=0.1, help="relative step of the central differences")
    ap.add_argument("--duration", type=float, default=10.0, help="[s] simulated (the lift starts at 6 s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/dragline")
    args = ap.parse_args()
    unknown = [v for v in args.variants if v not in RIGGING]
    if unknown or args.beds < 1 or not 0 < args.rel_step < 0.5:
        ap.error(f"--variants from {list(RIGGING)}, --beds >= 1, 0 < --rel-step < 0.5 (got {unknown or ''} "
                 f"{args.beds} {args.rel_step})")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"seed_paper": {k: v[1] for k, v in CASES.items()}, "beds": args.beds, "cases": {}, "rigging": {},
              "derivatives": {}, "prepared": {}}
    beds, snaps, walls, radius = {}, None, None, None

    def bed_for(dl, b):
        key = (dl.sizes, b)
        if key not in beds:
            t0 = time.perf_counter()
            beds[key] = dg.prepare(dl, jax.random.PRNGKey(args.seed + b))[0]
            report["prepared"][str(key)] = {"n": int(beds[key].n), "surface": dg.surface_height(beds[key]),
                                            "settle_s": time.perf_counter() - t0}
        return beds[key]

    for name in args.cases:
        dl = dg.Dragline(duration=args.duration, **CASES[name][0])
        rows, wear = [], []
        for b in range(args.beds):
            res = dg.fill(dl, bed_for(dl, b), snapshot_times=SNAPSHOTS if (name == "esco" and b == 0) else ())
            rows.append(summary(res))
            wear.append(res["wear"]["impact"]["wear_smoothed"])
            if b == 0:
                first, s = series(res), res["wear"]["s"]
                if name == "esco":
                    snaps, walls, radius = res["snapshots"], dg.ground(dl), np.asarray(bed_for(dl, 0).radius)
            print(name, "bed", b, {k: round(v, 3) for k, v in rows[-1].items()}, flush=True)
        report["cases"][name] = {"settings": dataclasses.asdict(dl), "seed": CASES[name][1], "beds": rows,
                                 "mean_se": ensemble_stats(rows), "series": first,
                                 "wear": {"s": s.tolist(), "impact": np.mean(wear, axis=0).tolist()}}
        write_json(out / "dragline.json", report)
    if args.derivatives:
        base = dict(CASES["esco"][0])
        for param, value in (("mu", dg.Dragline().mu), ("eps", dg.Dragline().eps)):
            h = args.rel_step * value
            per_bed = []
            for b in range(args.beds):
                dl = dg.Dragline(duration=args.duration, **base)
                up, down = (summary(dg.fill(dl, bed_for(dl, b), **{param: value + sign * h})) for sign in (1, -1))
                per_bed.append({k: (up[k] - down[k]) / (2 * h) for k in DERIVATIVES})
                print(f"d/d{param} bed {b}", {k: round(v, 3) for k, v in per_bed[-1].items()}, flush=True)
            report["derivatives"][param] = {"value": value, "step": h, "beds": per_bed, "mean_se": ensemble_stats(per_bed)}
            write_json(out / "dragline.json", report)
    for name in args.variants:
        dl = dg.Dragline(duration=args.duration, **{**CASES["esco"][0], **RIGGING[name]})
        res = dg.fill(dl, bed_for(dl, 0))
        report["rigging"][name] = {"changes": RIGGING[name], **summary(res), "series": series(res)}
        print(name, {k: round(v, 3) for k, v in summary(res).items()}, flush=True)
        write_json(out / "dragline.json", report)
    figures(report, snaps, walls, radius, out)
    for name, c in report["cases"].items():
        ms = c["mean_se"]
        print(f"{name}: " + ", ".join(f"{k} {ms[k][0]:.3g} +- {ms[k][1]:.2g}" for k in HEADLINE))
    for param, d in report["derivatives"].items():
        print(f"d/d{param}: " + ", ".join(f"{k} {v[0]:.3g} +- {v[1]:.2g}" for k, v in d["mean_se"].items()))


if __name__ == "__main__":
    main()
