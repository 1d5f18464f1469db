"""Angle of repose against particle shape and rolling resistance: a heap left by a loose column,
or a heap poured from a funnel.

Two protocols on a rough floor (a saw-tooth of 1 mm teeth, so that the bottom layer cannot
roll away). ``column``: a loose column of particles (random sequential fill of bounding
circles at an area fraction of 0.4) is released at once and collapses into a heap. ``poured``:
the same loose fill stands in a funnel (walls at 60 degrees, an orifice of 8 mean sizes,
70 mm above the floor) and drains through it onto the floor, so the heap grows from a stream
as a poured heap does. After ``--time`` seconds the upper flanks of the heap (the surface
between 25 % and 85 % of its height on either side of the peak) are fitted with straight lines,
and the angle of repose is the mean of the two flank angles. Every case uses the same sizes,
density, stiffness, friction and restitution; only the shape (aspect ratio A, sharpness n) or
the rolling resistance mu_r changes.

    python experiments/repose.py                       # the table in docs/particle-shapes.md
    python experiments/repose.py --cases 1,2,0 0.5,4,0 --seeds 0 1 --n 300
    python experiments/repose.py --protocol poured --cases 1,2,0 1,8,0 --time 1.2
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

import dem_jax as dj
from dem_jax import generate

WIDTH = 0.15  # [m] the column: about 2.4 times wider than tall at N = 300
ORIFICE_HEIGHT = 0.07  # [m] the funnel's orifice above the floor (poured)
ORIFICE_SIZES = 8  # the orifice width in mean particle sizes (poured)
DEFAULT_CASES = ["1,2,0", "1,2,0.1", "1,2,0.3", "0.5,2,0", "1,4,0", "1,8,0", "0.5,4,0", "0.5,8,0"]


SIZES = (3e-3, 5e-3)  # [m] major axes, uniform


def loose_area(aspect, sharpness, n) -> float:
    """[m^2] the area a loose fill of ``n`` particles takes (bounding circles at 0.4)."""
    bound = float(dj.particles.superellipse.bounding_radius(1.0, aspect, sharpness))
    return n * np.pi * (bound * np.mean(SIZES) / 2) ** 2 / 0.4


def loose_fill(key, aspect, sharpness, n, poly):
    group = generate.Subgroup(generate.uniform(*SIZES), aspect=aspect, sharpness=sharpness)
    return generate.fill_polygon(key, np.asarray(poly), [group], count=n)


def column(key, aspect, sharpness, n, width):
    """A loose column of ``n`` particles of ``width`` [m] standing on y = 0, and its height."""
    height = loose_area(aspect, sharpness, n) / width
    poly = [[-width / 2, 0.0], [width / 2, 0.0], [width / 2, height], [-width / 2, height]]
    return loose_fill(key, aspect, sharpness, n, poly), height


def funnel(key, aspect, sharpness, n, width):
    """A loose fill of ``n`` particles in a funnel of top ``width`` [m] (walls at 60 degrees, the
    orifice ORIFICE_SIZES mean sizes wide at ORIFICE_HEIGHT) under a bin as wide as its top, as
    tall as the fill needs: (particles, the funnel's and bin's walls, top [m])."""
    half_o, half_t = 0.5 * ORIFICE_SIZES * np.mean(SIZES), width / 2
    shoulder = ORIFICE_HEIGHT + (half_t - half_o) * np.tan(np.radians(60.0))
    area = (half_t + half_o) * (shoulder - ORIFICE_HEIGHT)
    top = shoulder + max(0.0, loose_area(aspect, sharpness, n) - area) / width + 0.01
    outline = [[-half_t, top], [-half_t, shoulder], [-half_o, ORIFICE_HEIGHT], [half_o, ORIFICE_HEIGHT],
               [half_t, shoulder], [half_t, top]]
    parts = loose_fill(key, aspect, sharpness, n, outline[1:5] + [outline[5], outline[0]])
    return parts, dj.join_walls(dj.walls.shapes.polyline(outline[:3]), dj.walls.shapes.polyline(outline[3:])), top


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


def run_case(aspect, sharpness, mu_r, seed, n, mu, seconds, protocol="column"):
    half = 0.25
    teeth = np.arange(-half, half + 1e-9, 2e-3)
    floor = np.stack([teeth, np.where(np.arange(len(teeth)) % 2 == 0, 0.0, 1e-3)], axis=1)
    walls = dj.join_walls(dj.walls.shapes.polyline(floor), dj.make_walls([[-half, 0.0], [half, 0.0]], [[-half, 0.05], [half, 0.05]]))
    key = jax.random.PRNGKey(seed)
    if protocol == "column":
        parts, height = column(key, aspect, sharpness, n, width=WIDTH)
        parts = parts.replace(pos=parts.pos.at[:, 1].add(1.5e-3))  # above the teeth
    else:
        parts, hopper, height = funnel(key, aspect, sharpness, n, width=WIDTH)
        walls = dj.join_walls(walls, hopper)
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
    pos = np.asarray(p.pos)
    below = pos[:, 1] < (ORIFICE_HEIGHT if protocol == "poured" else np.inf)  # what has left the funnel
    if not below.all():
        print(f"  {int((~below).sum())} particles still in the funnel after {seconds} s (A = {aspect}, n = {sharpness}, "
              f"seed {seed}): the heap is measured without them", flush=True)
    angle = heap_angle(pos[below], np.asarray(p.semi_axes[:, 1])[below], bin_width=4e-3)
    return angle, ke, time.perf_counter() - t0, steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="A,n,mu_r triples")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--time", type=float, default=1.0, help="seconds of flow before the heap is measured")
    ap.add_argument("--protocol", choices=["column", "poured"], default="column",
                    help="column: a loose column collapses; poured: the fill drains from a funnel onto the floor")
    args = ap.parse_args(argv)
    print(f"{args.protocol}: N = {args.n}, mu = {args.mu}, eps = 0.3, kn = 2e5 N/m, {args.time} s of flow; "
          "angle per seed and mean")
    print(f"{'A':>4} {'n':>4} {'mu_r':>5} | {'angles [deg]':>24} | {'mean':>5} | {'KE/particle [J]':>15} | {'wall s':>7}")
    for case in args.cases:
        aspect, sharpness, mu_r = (float(v) for v in case.split(","))
        out = [run_case(aspect, sharpness, mu_r, s, args.n, args.mu, args.time, args.protocol) for s in args.seeds]
        angles = [o[0] for o in out]
        print(f"{aspect:4.1f} {sharpness:4.0f} {mu_r:5.2f} | {' '.join(f'{a:5.1f}' for a in angles):>24} | "
              f"{np.mean(angles):5.1f} | {max(o[1] for o in out):15.2e} | {sum(o[2] for o in out):7.0f}", flush=True)


if __name__ == "__main__":
    main()
