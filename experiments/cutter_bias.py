"""The seed's sample-cutter bias study (section 9, Figures 19-20) as two 46-member ensembles.

Two cutter designs (A: 60 degree tips bevelled outside; B: sharper, symmetric 40 degree
tips) each take a sample from the same 46 ore streams (matched particle sets from one size
distribution), every design's 46 members in one vmapped program. Reported: each member's
score (mass-weighted mean diameter of the sample over that of the stream, x 100), each
design's mean bias with its 95 % Student-t interval, the paired comparison of A and B
(paired t-test), and, for the first ``--verify`` members, the same member run on its own
through the ordinary host driver (``dem_jax.run``) beside its ensemble score.

    python experiments/cutter_bias.py                 # 46 + 46 members, about 25 min on 2 cores
    python experiments/cutter_bias.py --quick         # 6 + 6 small members, about 4 min
    python experiments/cutter_bias.py --replot        # figures and report from the saved json

Writes results/cutter/{cutter.json, report.md, scores.png, paired.png, snapshot_A.png,
snapshot_B.png}. Our 2-D reading of the seed's geometry and every scaling:
dem_jax/scenarios/cutter.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import time

import jax
import numpy as np

import dem_jax as dj
from dem_jax import plot
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json, write_text
from dem_jax.measure import stats
from dem_jax.scenarios import cutter as ct

SEED = {"bias_percent": -9.0, "ci_half_width_percent": 8.0, "members": 46,
        "paired": "no significant difference between the two cutters (t-test); both biased low"}


def separate_run(cut: ct.Cutter, particles, cfg, n_steps: int, snapshot_at: float):
    """One member through the ordinary host driver, with the ensemble's config ``cfg``;
    returns (score, state at ``snapshot_at`` [s])."""
    walls, bodies = ct.cutter_walls(cut, particles.pos.dtype)
    every = cut.record_every
    snap_step = int(round(snapshot_at / cut.dt / every)) * every
    first = dj.run(particles, ct.cutter_params(cut, particles.pos.dtype), cfg, snap_step, walls=walls, bodies=bodies,
                   grow=True)
    rest = dj.run(first.state, ct.cutter_params(cut, particles.pos.dtype), first.config, n_steps - snap_step, grow=True)
    return float(ct.score(cut, rest.state, particles)), first.state


def summary_dict(s: stats.Summary) -> dict:
    return dataclasses.asdict(s)


def report(data: dict) -> str:
    a, b, p = data["summary"]["A"], data["summary"]["B"], data["paired"]
    lines = [
        "# Sample-cutter bias (seed section 9), ours beside the seed",
        "",
        f"Case: {data['case']}. Members per design: {data['members']} (matched particle sets).",
        "",
        "| | seed | ours, design A | ours, design B |",
        "|---|---|---|---|",
        f"| mean score - 100 [%] | {SEED['bias_percent']:+.0f} | {a['mean'] - 100:+.2f} | {b['mean'] - 100:+.2f} |",
        f"| 95 % CI half width [%] | {SEED['ci_half_width_percent']:.0f} | {(a['hi'] - a['lo']) / 2:.2f} | "
        f"{(b['hi'] - b['lo']) / 2:.2f} |",
        f"| 95 % CI of the mean score | - | [{a['lo']:.2f}, {a['hi']:.2f}] | [{b['lo']:.2f}, {b['hi']:.2f}] |",
        f"| members below 100 | more than half | {data['below_100']['A']} of {a['n']} | {data['below_100']['B']} of {b['n']} |",
        f"| particles sampled per member (mean) | - | {np.mean(data['sampled']['A']):.1f} | "
        f"{np.mean(data['sampled']['B']):.1f} |",
        "",
        f"Paired A - B: mean {p['difference']['mean']:+.2f}, 95 % CI [{p['difference']['lo']:.2f}, "
        f"{p['difference']['hi']:.2f}], t = {p['t']:.2f}, p = {p['p']:.3g} (seed: {SEED['paired']}).",
        "",
        f"Failed members: {data['failed'] or 'none'}. Particles left on the cutter's outside at the end "
        f"(counted as not sampled): A {sum(data['unresolved']['A'])}, B {sum(data['unresolved']['B'])}.",
        f"Wall time: A {data['wall_time']['A']:.0f} s, B {data['wall_time']['B']:.0f} s "
        f"({data['throughput']['A'] / 1e6:.2f} and {data['throughput']['B'] / 1e6:.2f} M particle-steps/s, "
        "real particles only, compile included).",
    ]
    if data.get("verify"):
        lines += ["", "Member run alone (dem_jax.run) against its ensemble score:", "",
                  "| design | member | ensemble | alone |", "|---|---|---|---|"]
        for v in data["verify"]:
            lines.append(f"| {v['design']} | {v['member']} | {v['ensemble']:.4f} | {v['alone']:.4f} |")
    return "\n".join(lines) + "\n"


def figures(data: dict, out: pathlib.Path) -> None:
    sa, sb = np.asarray(data["scores"]["A"], float), np.asarray(data["scores"]["B"], float)
    plot.save(plot.plot_member_scores({"design A": sa, "design B": sb}, ylabel="score (100 = unbiased)",
                                      title=f"Sample-cutter scores, {data['members']} particle sets each"),
              out / "scores.png")
    p = data["paired"]
    plot.save(plot.plot_paired(sa, sb, title=f"matched particle sets: paired t = {p['t']:.2f}, p = {p['p']:.2g}"),
              out / "paired.png")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--members", type=int, default=46)
    ap.add_argument("--quick", action="store_true", help="Cutter.small() and 6 members")
    ap.add_argument("--verify", type=int, default=2, help="members of each design also run alone")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/cutter")
    ap.add_argument("--replot", action="store_true")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        data = json.loads((out / "cutter.json").read_text())
        figures(data, out)
        write_text(out / "report.md", report(data))
        print(report(data))
        return

    members = 6 if args.quick else args.members
    make = ct.Cutter.small if args.quick else ct.Cutter
    keys = jax.random.split(jax.random.PRNGKey(args.seed), members)
    cut_a = make(design="A")
    streams, _ = ct.member_streams(cut_a, keys)
    data = {"case": ("Cutter.small()" if args.quick else "Cutter()") + f" {dataclasses.asdict(cut_a)}",
            "members": members, "seed": args.seed, "scores": {}, "sampled": {}, "unresolved": {}, "n_particles": {},
            "wall_time": {}, "throughput": {}, "summary": {}, "below_100": {}, "failed": {}, "verify": []}
    results = {}
    for design in ("A", "B"):
        cut = make(design=design)
        print(f"design {design}: {members} members, {streams[0].n} rows each, {cut.n_steps} steps", flush=True)
        r = ct.run_members(cut, streams, progress=True)
        results[design] = r
        accounted = r.sampled + r.records["left"][:, -1] + r.unresolved
        if not np.array_equal(accounted, r.n_particles):
            raise RuntimeError(f"design {design}: particles unaccounted for: {r.n_particles - accounted}")
        ok = np.isfinite(r.scores)
        data["scores"][design] = [float(x) for x in r.scores]
        data["sampled"][design] = r.sampled.tolist()
        data["unresolved"][design] = r.unresolved.tolist()
        data["n_particles"][design] = r.n_particles.tolist()
        data["wall_time"][design] = r.wall_time
        data["throughput"][design] = float(r.n_particles.sum() * r.n_steps / r.wall_time)
        data["summary"][design] = summary_dict(stats.summarize(r.scores[ok]))
        data["below_100"][design] = int(np.sum(r.scores[ok] < 100))
        if r.failed:
            data["failed"][design] = r.failed
        print(f"  scores mean {data['summary'][design]['mean']:.2f}, wall {r.wall_time:.0f} s", flush=True)
        for m in range(min(args.verify, members)):
            t0 = time.perf_counter()
            alone, snap = separate_run(cut, streams[m], r.config, r.n_steps, snapshot_at=cut.t_mid)
            print(f"  member {m} alone: {alone:.4f} vs ensemble {r.scores[m]:.4f} ({time.perf_counter() - t0:.0f} s)")
            data["verify"].append({"design": design, "member": m, "ensemble": float(r.scores[m]), "alone": alone})
            if m == 0:
                fig = plot.plot_snapshot(snap.particles.pos, snap.particles.radius, walls=snap.walls,
                                         active=snap.particles.active,
                                         title=f"design {design}, member 0, t = {cut.t_mid:.2f} s")
                (x, y), half = np.asarray(snap.bodies.ref[0]), 2.5 * cut.slot_depth
                fig.axes[0].set_xlim(x - half, x + half)
                fig.axes[0].set_ylim(y - 1.2 * half, y + 0.8 * half)
                plot.save(fig, out / f"snapshot_{design}.png")
    both = np.isfinite(results["A"].scores) & np.isfinite(results["B"].scores)
    paired = stats.paired_t_test(results["A"].scores[both], results["B"].scores[both])
    data["paired"] = {"difference": summary_dict(paired.difference), "t": paired.t, "p": paired.p}
    write_json(out / "cutter.json", data)
    figures(data, out)
    write_text(out / "report.md", report(data))
    print(report(data))


if __name__ == "__main__":
    main()
