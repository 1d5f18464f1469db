"""Angle of repose against particle shape and rolling resistance: a heap left by a loose column.

A loose column of particles (random sequential fill of bounding circles at an area fraction
of 0.4) is released on a rough floor (a saw-tooth of 1 mm teeth, so that the bottom layer
cannot roll away) and collapses into a heap; after ``--time`` seconds the upper flanks of the heap (the
surface between 25 % and 85 % of its height on either side of the peak) are fitted with
straight lines, and the angle of repose is the mean of the two flank angles. Every case uses
the same sizes, density, stiffness, friction and restitution; only the shape (aspect ratio
A, sharpness n) or the rolling resistance mu_r changes.

    python experiments/repose.py                       # the table in docs/particle-shapes.md
    python experiments/repose.py --cases 1,2,0 0.5,4,0 --seeds 0 1 --n 300
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

import dem_jax as dj
from dem_jax import generate

WIDTH = 0.15  # [m] the column: about 2.4 times wider than tall at N = 300
DEFAULT_CASES = ["1,2,0", "1,2,0.1", "1,2,0.3", "0.5,2,0", "1,4,0", "1,8,0", "0.5,4,0", "0.5,8,0"]


def column(key, aspect, sharpness, n, width, d=(3e-3, 5e-3)):
    """A loose column of ``n`` particles (major axes uniform in d) of ``width`` [m] standing on y = 0."""
    bound = float(dj.particles.superellipse.bounding_radius(1.0, aspect, sharpness))
    height = n * np.pi * (bound * np.mean(d) / 2) ** 2 / (0.4 * width)
    poly = np.array([[-width / 2, 0.0], [width / 2, 0.0], [width / 2, height], [-width / 2, height]])
    group = generate.Subgroup(generate.uniform(*d), aspect=aspect, sharpness=sharpness)
    return generate.fill_polygon(key, poly, [group], count=n), height


def heap_angle(pos, radius, bin_width):
    """Mean angle [deg] of the two upper flanks of a heap whose particles have centres ``pos``."""
    top = pos[:, 1] + radius
    edges = np.arange(pos[:, 0].min(), pos[:, 0].max() + bin_width, bin_width)
    k = np.digitize(pos[:, 0], edges) - 1
    x = 0.5 * (edges[:-1] + edges[1:])
    h = np.array([top[k == i].max() if np.any(k == i) else 0.0 for i in range(len(x))])
    peak = int(np.argmax(h))
    angles = []
    for side in (slice(0, peak + 1), slice(peak, len(x))):
        xs, hs = x[side], h[side]
        flank = (hs > 0.25 * h[peak]) & (hs < 0.85 * h[peak])
        if flank.sum() >= 3:
            angles.append(np.degrees(np.arctan(abs(np.polyfit(xs[flank], hs[flank], 1)[0]))))
    return float(np.mean(angles)) if angles else float("nan")


def run_case(aspect, sharpness, mu_r, seed, n, mu, seconds):
    parts, height = column(jax.random.PRNGKey(seed), aspect, sharpness, n, width=WIDTH)
    parts = parts.replace(pos=parts.pos.at[:, 1].add(1.5e-3))  # above the teeth
    half = 0.25
    teeth = np.arange(-half, half + 1e-9, 2e-3)
    floor = np.stack([teeth, np.where(np.arange(len(teeth)) % 2 == 0, 0.0, 1e-3)], axis=1)
    walls = dj.join_walls(dj.walls.shapes.polyline(floor), dj.make_walls([[-half, 0.0], [half, 0.0]], [[-half, 0.05], [half, 0.05]]))
    model = "linear-rolling" if mu_r > 0 else "linear"
    extra = {"mu_r": mu_r} if mu_r > 0 else {}
    params = dj.make_params(model, kn=2e5, mu=mu, eps=0.3, **extra)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-half - 0.01, -0.01), (half + 0.01, height + 0.02), walls=walls, contact_model=model,
                         max_neighbors=10)
    steps = int(seconds / dt) // 100 * 100
    t0 = time.perf_counter()
    res = dj.run(parts, params, cfg, steps, walls=walls, grow=True)
    p = res.state.particles
    ke = float(dj.measure.kinetic_energy(res.state)) / n
    angle = heap_angle(np.asarray(p.pos), np.asarray(p.semi_axes[:, 1]), bin_width=4e-3)
    return angle, ke, time.perf_counter() - t0, steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="A,n,mu_r triples")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--time", type=float, default=1.0, help="seconds of flow before the heap is measured")
    args = ap.parse_args(argv)
    print(f"N = {args.n}, mu = {args.mu}, eps = 0.3, kn = 2e5 N/m, {args.time} s of flow; angle per seed and mean")
    print(f"{'A':>4} {'n':>4} {'mu_r':>5} | {'angles [deg]':>24} | {'mean':>5} | {'KE/particle [J]':>15} | {'wall s':>7}")
    for case in args.cases:
        aspect, sharpness, mu_r = (float(v) for v in case.split(","))
        out = [run_case(aspect, sharpness, mu_r, s, args.n, args.mu, args.time) for s in args.seeds]
        angles = [o[0] for o in out]
        print(f"{aspect:4.1f} {sharpness:4.0f} {mu_r:5.2f} | {' '.join(f'{a:5.1f}' for a in angles):>24} | "
              f"{np.mean(angles):5.1f} | {max(o[1] for o in out):15.2e} | {sum(o[2] for o in out):7.0f}", flush=True)


if __name__ == "__main__":
    main()
