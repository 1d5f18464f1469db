"""The seed's idler-induced segregation on a conveyor belt (section 8, Fig. 18): the
segregation index and the signed separation of a binary mixture against the distance
travelled, the segregation rate, and a sweep over the size ratio D and the mass ratio M.

    python experiments/conveyor_segregation.py --duration 30          # the seed's belt, 90 m (~10 min)
    python experiments/conveyor_segregation.py --sweep --duration 20 --size-ratios 1.5 2.5 --mass-ratios 1
    python experiments/conveyor_segregation.py --small --duration 3   # a quick check (the tests' belt)
    python experiments/conveyor_segregation.py --from-run results/run-conveyor   # a `dem-jax run conveyor` folder

The seed's distances take hours: run them with the resumable ``dem-jax run conveyor`` (a
settings file with ``duration = "450 s"`` is 1 350 m) and read its folder with --from-run, while
it runs or after. Writes results/conveyor_segregation/{conveyor.json, series.npz, index.png,
layers.png, spectrum.png, snapshots.png} and, with --sweep, sweep.json. Scalings: dem_jax/scenarios/conveyor.py.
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
from dem_jax.io.trajectory import read_trajectory
from dem_jax.scenarios import conveyor as C
from dem_jax.scenarios.files import read_settings
from dem_jax.scenarios.runner import read_member
from dem_jax.scenarios.vibration_segregation import separation_rate

SEED = {"300 m": "the upper region of the belt material has become devoid of fines",
        "1350 m": "almost complete separation, small particles adjacent to the belt, the large ones above",
        "rates": "about linear in D and M; the second mechanism 2-4x slower than the first",
        "periods": "fluctuations with periods around 4 s and 65-85 s"}


STAGES = (6.0, 90.0, 300.0, 600.0, 900.0, 1350.0)  # [m] distances the table reports, where reached
BANDS = ((1.5, 20.0), (20.0, None))  # [s] periods searched for the strongest fluctuation (None: a third of the run)


def rates(c: C.Conveyor, t, records) -> dict:
    """The run's rates and levels from its records (t (R,) [s]; "index", "separation", "y", "vx")."""
    res = {"rate_per_s": separation_rate(t, records["separation"]),
           "index_start": float(records["index"][:5].mean()), "index_end": float(records["index"][-5:].mean()),
           "separation_start": float(records["separation"][:5].mean()),
           "separation_end": float(records["separation"][-5:].mean()),
           "idler_period_s": C.passage_period(t, records["y"]), "mean_vx": float(records["vx"].mean())}
    res["rate_per_m"] = res["rate_per_s"] / c.belt_speed
    return res


def run_one(c: C.Conveyor, key, frames: bool = False):
    """(rates, t, records, frames) of one run from a fresh bed (frames: [(time [s], pos, radius, small)] at
    the start and at the end of each of the host driver's chunks)."""
    t0 = time.perf_counter()
    bed = C.prepare(c, key)
    t_prep = time.perf_counter() - t0
    shots = [(0.0, bed)]
    out = C.simulate(c, bed, progress=True, callback=(lambda s: shots.append(
        (int(s.step) * c.dt, jax.tree_util.tree_map(np.asarray, s.particles)))) if frames else None)
    res = {"counts": c.counts, "times_s": {"prepare": t_prep, "run": time.perf_counter() - t0 - t_prep},
           **rates(c, out["t"], out)}
    frames = [(t, np.asarray(p.pos), np.asarray(p.radius), np.asarray(p.material) == 1) for t, p in shots]
    return res, out["t"], out, frames


def from_run(folder: pathlib.Path):
    """(settings, t, records, frames) of member 0 of a ``dem-jax run conveyor`` folder, as far as
    it has run."""
    c = read_settings(folder / "settings.toml", C.Conveyor, C.CONVEYOR_FILE)
    rec = read_member(folder / "member_0")
    if len(rec["time"]) < 10:
        raise SystemExit(f"{folder}: fewer than 10 records so far; wait for the run's first segments")
    tr = read_trajectory(folder / "member_0" / "trajectory.h5")
    small = tr["species"] == 1
    frames = [(float(t), pos, tr["radius"], small) for t, pos in zip(tr["time"], tr["position"])]
    return c, rec["time"], rec, frames


def report(c: C.Conveyor, t, records, frames, out_dir: pathlib.Path, extra: dict) -> dict:
    """Tables, series and figures of one belt run: the separation and index at the seed's
    distances, the two mechanisms' layer shares and rates, the fluctuation periods."""
    d = t * c.belt_speed
    stages = []
    for s in STAGES:
        sel = (d >= s - 15) & (d < s + 15)  # 10 s of belt time around the distance
        if s <= d[-1] and sel.any():
            stages.append({"distance_m": s, "separation": float(records["separation"][sel].mean()),
                           "index": float(records["index"][sel].mean())})
    ft, lb = C.layer_shares(c, np.stack([f[1] for f in frames]), frames[0][2], frames[0][3])
    tf = np.array([f[0] for f in frames])
    res = {**extra, **rates(c, t, records), "distance_m": float(d[-1]), "stages": stages,
           "fines_in_top_third": {"start": float(ft[0]), "end": float(ft[-1]),
                                  "rate_per_100m": 100 * separation_rate(tf * c.belt_speed, ft)},
           "large_in_bottom_third": {"start": float(lb[0]), "end": float(lb[-1]),
                                     "rate_per_100m": 100 * separation_rate(tf * c.belt_speed, lb)},
           "fluctuations": [None if f is None else {"band_s": band, "period_s": f[0], "prominence": f[1]}
                            for band, f in zip(BANDS, C.fluctuation_periods(t, records["separation"], BANDS))]}
    print({k: v for k, v in res.items() if k not in ("conveyor", "seed")}, flush=True)
    write_json(out_dir / "conveyor.json", {"seed": SEED, "conveyor": dataclasses.asdict(c), **res})
    np.savez_compressed(out_dir / "series.npz", t=t, index=records["index"], separation=records["separation"],
                        vx=records["vx"], frame_t=tf, fines_top=ft, large_bottom=lb)
    title = f"belt at {c.belt_speed} m/s, D = {c.size_ratio}, M = {c.mass_ratio}"
    fig = plot.plot_curves(d, {"segregation index": (records["index"], None, "-"),
                               "separation (y_large - y_small) / depth": (records["separation"], None, "-")},
                           xlabel="distance travelled [m]", title=title)
    plot.save(fig, out_dir / "index.png")
    fig = plot.plot_curves(tf * c.belt_speed, {"fines' share of the top third": (ft, None, "o-"),
                                               "large discs' share of the bottom third": (lb, None, "s-")},
                           xlabel="distance travelled [m]", ylabel="area share", title=title)
    plot.save(fig, out_dir / "layers.png")
    periods, power = C.detrended_spectrum(t, records["separation"])
    fig = plot.plot_curves(periods, {"separation, detrended": (power / power.max(), None, "-")}, xlabel="period [s]",
                           ylabel="power (of its largest)", title=title, logx=True, logy=True)
    for lo, hi in ((3.0, 5.0), (65.0, 85.0)):  # the seed's two modes
        fig.axes[0].axvspan(lo, hi, color="0.85")
    plot.save(fig, out_dir / "spectrum.png")
    plt = plot._plt()
    picks = sorted({0, int(np.argmin(np.abs(tf * c.belt_speed - 300.0))), len(frames) - 1})
    fig, axes = plt.subplots(len(picks), 1, figsize=(10, 2.2 * len(picks)), squeeze=False)
    walls = C.belt_walls(c)
    for ax, k in zip(axes[:, 0], picks):
        _, pos, radius, small = frames[k]
        plot.plot_snapshot(pos, radius, walls=walls, ax=ax, title=f"{tf[k] * c.belt_speed:.0f} m")
        ax.collections[0].set_facecolor(np.where(small, "0.85", "0.3"))
        ax.set_xlim(0, c.idler_spacing)
        ax.set_xlabel("")
    plot.save(fig, out_dir / "snapshots.png")
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=30.0, help="[s] on the belt (x belt speed = distance)")
    ap.add_argument("--small", action="store_true", help="the tests' 1 m span at 1 m/s")
    ap.add_argument("--sweep", action="store_true", help="rates over size ratios D and mass ratios M")
    ap.add_argument("--size-ratios", type=float, nargs="+", default=[1.5, 2.0, 2.5])
    ap.add_argument("--mass-ratios", type=float, nargs="+", default=[1.0])
    ap.add_argument("--from-run", type=pathlib.Path, default=None,
                    help="read a `dem-jax run conveyor` folder (running or finished) instead of running")
    ap.add_argument("--out", default="results/conveyor_segregation")
    args = ap.parse_args()
    out_dir = pathlib.Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.from_run is not None:
        c, t, records, frames = from_run(args.from_run)
        report(c, t, records, frames, out_dir, {"from_run": str(args.from_run)})
        return
    make = C.Conveyor.small if args.small else C.Conveyor
    if args.sweep:
        rows = []
        for D in args.size_ratios:
            for M in args.mass_ratios:
                c = make(size_ratio=D, mass_ratio=M, duration=args.duration)
                res, *_ = run_one(c, jax.random.key(0))
                rows.append({"size_ratio": D, "mass_ratio": M, **res})
                print(rows[-1], flush=True)
                write_json(out_dir / "sweep.json", {"seed": SEED, "rows": rows})
        return
    c = make(duration=args.duration)
    res, t, records, frames = run_one(c, jax.random.key(0), frames=True)
    report(c, t, records, frames, out_dir, {"counts": res["counts"], "times_s": res["times_s"]})


if __name__ == "__main__":
    main()
