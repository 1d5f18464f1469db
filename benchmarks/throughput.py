"""Throughput of the engine on dense settled packings.

For each N: compile time, particle-steps per second in float32 and float64, and peak memory
(XLA's compiled memory analysis: arguments + outputs + temporaries of one chunk).

With ``--shape superellipse`` each disc of the packing becomes a super-ellipse (A = 0.5,
n = 4, random orientation) inscribed in it, so the bed starts without overlaps and settles
under gravity while it is timed; ``--shape disc superellipse`` runs both, side by side.
With ``--dim 3`` the bed is one of spheres (benchmarks/packing.py, settled_packing_3d) in a
box of planes, linear law at kn = 1e4 N/m; ``--walls planes mesh`` runs it also in the same box
made of 10 triangles, side by side. ``--tiles K`` sets K copies of a 2-D bed side by side, a wall
between neighbours (each copy rests as it settled, so large beds need no settling of their own).

    python benchmarks/throughput.py                 # N = 1000, 4000, 16000, 64000
    python benchmarks/throughput.py --n 16000 --rebuild-every 10 100 --json
    python benchmarks/throughput.py --n 4000 16000 --shape disc superellipse --dtype float32 --rebuild-every 10
    python benchmarks/throughput.py --dim 3 --n 4000 32000 --dtype float32
    python benchmarks/throughput.py --dim 3 --n 4000 --dtype float32 --walls planes mesh
    python benchmarks/throughput.py --n 16000 --tiles 4 16 --dtype float32   # 64 000 and 256 000 discs
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)  # float64 available; each run picks its dtype

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import dem_jax as dj  # noqa: E402
from dem_jax.compile_options import jit_forward  # noqa: E402

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from packing import KN, KN_3D, settled_packing, settled_packing_3d  # noqa: E402

SHAPE_COST = {"disc": 1, "superellipse": 40, "sphere": 4, "sphere-mesh": 4}  # the work per timed call is divided by this


def make_particles(packing, shape, dtype):
    """The packing's discs, or super-ellipses (A = 0.5, n = 4) inscribed in them."""
    if shape == "disc":
        return dj.make_discs(packing["pos"], packing["radius"], dtype=dtype)
    aspect, sharpness = 0.5, 4.0
    fit = 1.0 / float(dj.particles.superellipse.bounding_radius(1.0, aspect, sharpness))
    angle = np.random.default_rng(0).uniform(0, np.pi, len(packing["radius"]))
    return dj.make_superellipses(packing["pos"], packing["radius"] * fit * 0.999, aspect, sharpness, angle=angle, dtype=dtype)


def tiled(packing, width, height, tiles: int):
    """``tiles`` copies of a settled bed side by side in x, each in its own cell of one box (a
    wall between neighbours, so every copy rests as it settled): (packing, walls, width)."""
    pos = np.concatenate([packing["pos"] + [i * width, 0.0] for i in range(tiles)])
    top = height + 1e-3
    a = [(0.0, 0.0), (0.0, top)] + [(i * width, 0.0) for i in range(tiles + 1)]
    b = [(tiles * width, 0.0), (tiles * width, top)] + [(i * width, top) for i in range(tiles + 1)]
    return dict(pos=pos, radius=np.tile(packing["radius"], tiles)), (a, b), tiles * width


def setup(n, dtype, rebuild_every, shape="disc", tiles=1):
    """The settled bed of n discs (``tiles`` copies of it side by side: tiles x n discs) in its
    box, fixed rebuilds: (state, params, config)."""
    packing, width, height = settled_packing(n)
    packing, (a, b), width = tiled(packing, width, height, tiles)
    parts = make_particles(packing, shape, dtype)
    params = dj.make_params(kn=KN, mu=0.5, eps=0.5, dtype=dtype)
    dt = dj.stable_timestep(parts, params)
    lo, hi = (-1e-3, -1e-3), (width + 1e-3, height + 2e-3)
    walls = dj.make_walls(a, b, dtype=dtype)
    cfg = dj.make_config(parts, dt, lo, hi, rebuild="fixed", rebuild_every=rebuild_every, skin=0.2e-3, max_neighbors=8, walls=walls)
    state = jax.jit(dj.init_state, static_argnums=3)(parts, walls, params, cfg)
    return state, params, cfg


def setup_3d(n, dtype, rebuild_every, mesh=False):
    """The settled bed of n spheres in its box of planes (or of triangles; open top), fixed rebuilds."""
    packing, side, height = settled_packing_3d(n)
    parts = dj.make_spheres(packing["pos"], packing["radius"], dtype=dtype)
    params = dj.make_params(kn=KN_3D, mu=0.5, eps=0.5, gravity=(0.0, 0.0, -9.81), dtype=dtype)
    box = dj.walls.planes.box_triangles if mesh else dj.box_planes
    planes = box((0.0, 0.0, 0.0), (side, side, height + 1e-3), open_top=True, dtype=dtype)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3,) * 3, (side + 1e-3, side + 1e-3, height + 2e-3),
                         rebuild="fixed", rebuild_every=rebuild_every, skin=0.2e-3, max_neighbors=12, walls=planes)
    state, cfg = dj.simulate.start_state(parts, params, cfg, planes, grow=True)
    return state, params, cfg


def bench(n, dtype, rebuild_every, steps, shape="disc", tiles=1):
    if shape.startswith("sphere"):
        state, params, cfg = setup_3d(n, dtype, rebuild_every, mesh=shape == "sphere-mesh")
    else:
        state, params, cfg = setup(n, dtype, rebuild_every, shape, tiles)
    n = state.particles.n
    steps = max(rebuild_every, steps // rebuild_every * rebuild_every)
    fn = jit_forward(lambda s, p: dj.rollout(s, p, cfg, steps)[0])  # compiled as dj.run compiles
    t0 = time.perf_counter()
    compiled = fn.lower(state, params).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    peak = None
    if mem is not None:
        peak = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    out = compiled(state, params)  # warm-up
    jax.block_until_ready(out)
    if int(out.diag.flags):
        raise RuntimeError(f"benchmark run set flags {dj.ErrorCode(int(out.diag.flags))!r}")
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(out, params))
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {
        "n": n,
        "shape": shape,
        "dtype": jnp.dtype(dtype).name,
        "rebuild_every": rebuild_every,
        "steps": steps,
        "compile_s": round(compile_s, 3),
        "seconds": round(best, 4),
        "particle_steps_per_s": n * steps / best,
        "peak_bytes": peak,
        "contacts_per_particle": float(dj.measure.coordination(out, cfg)),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 4000, 16000, 64000])
    ap.add_argument("--rebuild-every", type=int, nargs="+", default=[10, 100])
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"])
    ap.add_argument("--particle-steps", type=float, default=2e7, help="work per timed call")
    ap.add_argument("--shape", nargs="+", default=["disc"], choices=sorted(SHAPE_COST))
    ap.add_argument("--dim", type=int, default=2, choices=(2, 3), help="3: spheres (overrides --shape)")
    ap.add_argument("--walls", nargs="+", default=["planes"], choices=["planes", "mesh"],
                    help="--dim 3: the box as planes, as triangles, or both")
    ap.add_argument("--tiles", type=int, nargs="+", default=[1],
                    help="2-D: also K copies of each bed side by side, walls between (K x N discs)")
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    args = ap.parse_args(argv)
    if args.dim == 3 and args.tiles != [1]:
        ap.error("--tiles is for the 2-D beds")
    if args.dim == 3:
        args.shape = ["sphere" if w == "planes" else "sphere-mesh" for w in args.walls]
    rows = []
    print(f"{'N':>7} {'shape':>12} {'dtype':>8} {'n_s':>4} {'compile s':>9} {'Mpart-steps/s':>13} {'peak MB':>8} {'z':>5} {'cost':>5}")
    for n, tiles in ((n, k) for n in args.n for k in args.tiles):
        for dtype in args.dtype:
            for ns in args.rebuild_every:
                base = None
                for shape in args.shape:
                    steps = int(max(ns, args.particle_steps / SHAPE_COST[shape] // (n * tiles)))
                    r = bench(n, jnp.dtype(dtype), ns, steps, shape, tiles)
                    rows.append(r)
                    base = base or r["particle_steps_per_s"]
                    peak = f"{r['peak_bytes'] / 1e6:8.1f}" if r["peak_bytes"] else "     n/a"
                    print(f"{r['n']:>7} {shape:>12} {r['dtype']:>8} {ns:>4} {r['compile_s']:>9.2f} "
                          f"{r['particle_steps_per_s'] / 1e6:>13.4f} {peak} {r['contacts_per_particle']:>5.2f} "
                          f"{base / r['particle_steps_per_s']:>5.1f}", flush=True)
    if args.json:
        print(json.dumps({"benchmark": "throughput", "device": str(jax.devices()[0]), "rows": rows}))


if __name__ == "__main__":
    main()
