"""The seed's dragline (section 6, Figures 12-14): an ESCO bucket with 10-30 cm and mono-sized
20 cm overburden and an HP bucket with 10-30 cm, each a free body on drag, hoist and dump
ropes; drag and mass in the bucket against time, the drag coefficient, peak drag and final
spoil mass beside the seed's; and the bucket's sensitivity to its rigging.

    python experiments/dragline.py                          # 3 cases + 4 rigging variants, ~25 min on 2 cores
    python experiments/dragline.py --cases esco --variants  # one case, no rigging study

Writes results/dragline/{dragline.json, drag_mass.png, snapshots.png, rigging.png} (JSON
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


def summary(out: dict) -> dict:
    keys = ("drag_coefficient", "peak_drag", "final_mass", "final_load", "max_pitch_deg", "wall_time")
    row = {k: float(out[k]) for k in keys}
    row["max_mass"] = float(np.max(out["mass"]))
    row["mean_drag_tension"] = float(np.mean(out["tension"][:, 0][out["t"] < 6.0]))
    return row


def series(out: dict, every: int = 5) -> dict:
    return {"t": out["t"][::every].tolist(), "drag": out["drag"][::every].tolist(), "mass": out["mass"][::every].tolist(),
            "load": out["load"][::every].tolist(),
            "angle_deg": np.degrees(out["angle"][::every]).tolist(), "y": out["ref"][::every, 1].tolist()}


def figures(report: dict, snaps, walls, radius, out: pathlib.Path) -> None:
    plt = plot._plt()
    cases = report["cases"]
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
    ap.add_argument("--variants", nargs="*", default=list(RIGGING), help="rigging variants of the ESCO case (none: skip)")
    ap.add_argument("--duration", type=float, default=10.0, help="[s] simulated (the lift starts at 6 s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/dragline")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"seed_paper": {k: v[1] for k, v in CASES.items()}, "cases": {}, "rigging": {}, "beds": {}}
    beds, snaps, walls, radius = {}, None, None, None

    def bed_for(dl):
        key = dl.sizes
        if key not in beds:
            t0 = time.perf_counter()
            beds[key] = dg.prepare(dl, jax.random.PRNGKey(args.seed))[0]
            report["beds"][str(key)] = {"n": int(beds[key].n), "surface": dg.surface_height(beds[key]),
                                        "settle_s": time.perf_counter() - t0}
        return beds[key]

    for name in args.cases:
        dl = dg.Dragline(duration=args.duration, **CASES[name][0])
        bed = bed_for(dl)
        res = dg.fill(dl, bed, snapshot_times=SNAPSHOTS if name == "esco" else ())
        report["cases"][name] = {"settings": dataclasses.asdict(dl), "seed": CASES[name][1], **summary(res),
                                 "series": series(res)}
        if name == "esco":
            snaps, walls, radius = res["snapshots"], dg.ground(dl), np.asarray(bed.radius)
        print(name, {k: round(v, 3) for k, v in summary(res).items()}, flush=True)
        write_json(out / "dragline.json", report)
    for name in args.variants:
        dl = dg.Dragline(duration=args.duration, **{**CASES["esco"][0], **RIGGING[name]})
        res = dg.fill(dl, bed_for(dl))
        report["rigging"][name] = {"changes": RIGGING[name], **summary(res), "series": series(res)}
        print(name, {k: round(v, 3) for k, v in summary(res).items()}, flush=True)
        write_json(out / "dragline.json", report)
    figures(report, snaps, walls, radius, out)


if __name__ == "__main__":
    main()
