"""The seed's slot hopper (section 11, Figs 23-24): mass flow and velocity through four sample
lines against time, the wall loads, and the discharge rate against the slot width beside the
2-D Beverloo law.

    python experiments/hopper.py                       # the seed's case, 1 fill (~6 min on 2 cores)
    python experiments/hopper.py --members 3           # 3 fills: standard errors
    python experiments/hopper.py --beverloo --members 2    # slots of 0.14-0.32 m (~25 min)
    python experiments/hopper.py --small --duration 1      # a quick check (the test suite's hopper)

Writes results/hopper/{hopper.json, snapshots.png, lines.png} and, with --beverloo,
results/hopper/{beverloo.json, beverloo.png}. Scalings: dem_jax/scenarios/hopper.py.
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
from dem_jax.scenarios import hopper as H

SEED = {"mass_rate": "declines linearly from its initial peak of 600 to 450 kg/s; the same on every covered line",
        "speeds": "about 0.4 m/s on the two upper lines, 0.7 m/s halfway down the convergent section, "
                  "about 3 m/s just below the opening",
        "walls": "much of the weight of the solids is transmitted to the walls rather than to the opening"}
LINES = ("opening", "halfway down the convergent section", "walls become vertical", "near the top",
         "just below the opening")


def mean_sem(x):
    """Mean and standard error of a list of member values (nan with one member)."""
    x = np.asarray(x, float)
    return float(x.mean()), (float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan"))


def wall_share(h: H.SlotHopper, out: dict) -> np.ndarray:
    """(R,) the share of the weight of the bed inside the hopper that its walls carry."""
    pos, mass = out["records"]["pos"], out["mass"]
    inside = (pos[:, :, 1] > 0) @ mass
    return -out["records"]["wall_force"][:, :, 1].sum(axis=1) / (H.G * np.maximum(inside, 1e-30))


def one_fill(h: H.SlotHopper, key) -> dict:
    t0 = time.perf_counter()
    bed = H.fill(h, key)
    t_fill = time.perf_counter() - t0
    out = H.simulate(h, bed)
    a = H.analyse(h, out)
    a["wall_share"] = wall_share(h, out)[:: max(1, len(out["t"]) // len(a["t"]))][: len(a["t"])]
    a["steady_rate"] = H.steady_rate(out["t"], a["discharged"], out["mass"].sum())
    a["times"] = {"fill_s": t_fill, "run_s": time.perf_counter() - t0 - t_fill}
    return {"analysis": a, "out": out, "bed": bed}


def covered(a: dict, line: int) -> np.ndarray:
    """Windows after the start-up (the first 0.2 s) in which the bed's surface is still above
    ``line`` (its crossing rate has not yet fallen below half the slot's)."""
    rate = a["crossing_rate"]
    return (a["t"] > 0.2) & (rate[:, line] > 0.5 * rate[:, 0])


def figures(h: H.SlotHopper, fills: list, out: pathlib.Path) -> None:
    plt = plot._plt()
    first = fills[0]
    rec, bed = first["out"]["records"], first["bed"]
    layers = np.floor(np.asarray(bed.pos[:, 1]) / (4 * h.d_max)) % 2  # horizontal bands of the settled bed
    walls = H.hopper_walls(h)
    t = first["out"]["t"]
    left = (rec["pos"][:, :, 1] > 0).sum(axis=1)  # discs still in the hopper
    t_empty = t[np.argmax(left < 0.05 * left[0])] if (left < 0.05 * left[0]).any() else t[-1]
    shots = [0.0, 0.25 * t_empty, 0.5 * t_empty, 0.75 * t_empty]
    fig, axes = plt.subplots(1, len(shots), figsize=(3.2 * len(shots), 5.2))
    for ax, ts in zip(axes, shots):
        k = int(np.argmin(np.abs(t - ts)))
        pos = np.asarray(bed.pos) if ts == 0 else rec["pos"][k]
        plot.plot_snapshot(pos, np.asarray(bed.radius), color=None, walls=walls, active=pos[:, 1] > -h.drop, ax=ax,
                           title=f"t = {0.0 if ts == 0 else t[k]:.2f} s")
        ax.collections[0].set_facecolor(np.where(layers[pos[:, 1] > -h.drop] > 0, "tab:orange", "tab:blue"))
        ax.set_xlabel("")
        ax.set_ylabel("")
    plot.save(fig, out / "snapshots.png")

    a = first["analysis"]
    labels = [f"{line + 1}: {name}" for line, name in enumerate(LINES[: len(h.heights)])]
    plot.save(plot.plot_lines(a["t"], a["band_speed"], a["crossing_rate"], labels), out / "lines.png")


def seed_case(args, out: pathlib.Path) -> None:
    h = (H.SlotHopper.small if args.small else H.SlotHopper)(duration=args.duration)
    fills = [one_fill(h, jax.random.key(k)) for k in range(args.members)]
    report = {"seed": SEED, "hopper": dataclasses.asdict(h), "n_discs": h.n_discs, "lines": {}}
    for line, name in enumerate(LINES[: len(h.heights)]):
        rates, speeds, band, ends, peaks = [], [], [], [], []
        for f in fills:
            a = f["analysis"]
            sel = covered(a, line)
            if not sel.any():  # uncovered before the start-up ended
                sel = a["crossing_rate"][:, line] > 0.5 * a["crossing_rate"][:, 0]
            rates.append(a["crossing_rate"][sel, line].mean())
            band.append(a["band_rate"][sel, line].mean())
            speeds.append(a["band_speed"][sel, line].mean())
            peaks.append(a["crossing_rate"][:, line].max())
            ends.append(a["t"][sel].max() if sel.any() else np.nan)
        row = {"height_m": h.heights[line]}
        for key, v in (("rate", rates), ("band_rate", band), ("speed", speeds), ("peak_rate", peaks),
                       ("covered_until_s", ends)):
            row[key], row[key + "_sem"] = mean_sem(v)
        f0 = fills[0]["analysis"]
        row["mass_balance"] = {"crossed": float(f0["crossed"][line]), "lost_above": float(f0["lost_above"][line])}
        report["lines"][name] = row
        print(name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    a0 = fills[0]["analysis"]
    slot = a0["crossing_rate"][:, 0]
    sel = covered(a0, 2)
    report["slot_rate_trend"] = {"first_s": float(a0["t"][sel].min()), "last_s": float(a0["t"][sel].max()),
                                 "rate_first": float(slot[sel][:3].mean()), "rate_last": float(slot[sel][-3:].mean())}
    report["steady_rate"], report["steady_rate_sem"] = mean_sem([f["analysis"]["steady_rate"] for f in fills])
    share = np.array([f["analysis"]["wall_share"] for f in fills])
    report["wall_share_of_weight"] = {"start": float(share[:, :3].mean()), "while_draining": float(share[:, sel].mean())}
    report["bulk_density"] = float(np.mean([f["analysis"]["bulk_density"] for f in fills]))
    report["times"] = [f["analysis"]["times"] for f in fills]
    print({k: report[k] for k in ("slot_rate_trend", "steady_rate", "wall_share_of_weight", "bulk_density")}, flush=True)
    write_json(out / "hopper.json", report)
    a0 = fills[0]["analysis"]
    np.savez_compressed(out / "lines.npz", t=a0["t"], crossing_rate=a0["crossing_rate"], band_rate=a0["band_rate"],
                        band_speed=a0["band_speed"], heights=np.array(h.heights))
    figures(h, fills, out)


def beverloo(args, out: pathlib.Path) -> None:
    rows = []
    for D in args.outlets:
        make = H.SlotHopper.small if args.small else H.SlotHopper
        h = make(outlet=D, fill_height=args.fill_height, duration=args.duration, sample_heights=(0.0,))
        rates, rho = [], []
        for k in range(args.members):
            f = one_fill(h, jax.random.key(k))
            rates.append(f["analysis"]["steady_rate"])
            rho.append(f["analysis"]["bulk_density"])
        m, s = mean_sem(rates)
        rows.append({"outlet": D, "rate": m, "rate_sem": s, "rates": rates,
                     "bulk_density": float(np.mean(rho)), "D_over_d": D / h.d_mean})
        print(rows[-1], flush=True)
        write_json(out / "beverloo.json", {"rows": rows})
    rho_b = float(np.mean([r["bulk_density"] for r in rows]))
    D, W = np.array([r["outlet"] for r in rows]), np.array([r["rate"] for r in rows])
    fit = H.beverloo_fit(D, W, h.d_mean, rho_b)
    report = {"rows": rows, "bulk_density": rho_b, "d_mean": h.d_mean, "fit": {"C": fit["C"], "k": fit["k"],
              "residuals": fit["residuals"].tolist(), "relative_residuals": (fit["residuals"] / W).tolist()}}
    print(report["fit"], flush=True)
    write_json(out / "beverloo.json", report)
    plot.save(H.beverloo_figure(D, W, [r["rate_sem"] for r in rows], fit, h.d_mean, rho_b, "2-D Beverloo"),
              out / "beverloo.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=1, help="independent fills (standard errors from 2 on)")
    ap.add_argument("--duration", type=float, default=None, help="[s] of discharge (default 6, Beverloo 2)")
    ap.add_argument("--beverloo", action="store_true", help="the discharge rate against the slot width")
    ap.add_argument("--outlets", type=float, nargs="+", default=[0.14, 0.18, 0.22, 0.26, 0.32])
    ap.add_argument("--fill-height", type=float, default=1.0, help="[m] of bed above the transition (Beverloo)")
    ap.add_argument("--small", action="store_true", help="the small test hopper (a quick check of the script)")
    ap.add_argument("--out", default="results/hopper")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.beverloo:
        args.duration = args.duration or 2.0
        beverloo(args, out)
    else:
        args.duration = args.duration or 6.0
        seed_case(args, out)


if __name__ == "__main__":
    main()
