"""Dense settled packings of polydisperse discs for benchmarks (cached as .npz).

Diameters uniform in 0.75-1.5 mm, density 2500 kg/m^3, in a box of aspect ~1, settled under
gravity until the kinetic energy is small; about 4 contacts per particle.
"""

from __future__ import annotations

import os
import pathlib

import jax
import numpy as np

import dem_jax as dj

D_MIN, D_MAX = 0.75e-3, 1.5e-3
KN = 1e5  # the benchmark stiffness [N/m]: overlaps of ~1 % at the bottom of the tallest bed
KN_FILL = 1e4  # softer stiffness for the fall (fewer steps), relaxed to KN afterwards
CACHE = pathlib.Path(os.environ.get("DEM_JAX_CACHE", pathlib.Path.home() / ".cache" / "dem-jax"))


def box_for(n):
    width = np.sqrt(n) * 1.2 * D_MAX
    return width


# Beds this large are tiled from four copies of a settled quarter, side by side in x (each copy
# rests against its own wall line, so the seams have at most wall-scale overlaps): settling
# them from scratch would take about an hour on a 2-core machine.
TILED = {64000: 16000}


def _tiled(n, seed, verbose):
    quarter, width, height = settled_packing(TILED[n], seed, verbose)
    k = n // TILED[n]
    pos = np.concatenate([quarter["pos"] + [i * width, 0.0] for i in range(k)])
    parts = dj.make_discs(pos, np.tile(quarter["radius"], k))
    walls = dj.box_walls((0.0, 0.0), (k * width, height + D_MAX))
    params = dj.make_params(kn=KN, mu=0.3, eps=0.3)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (k * width + 1e-3, height + D_MAX + 1e-3),
                         skin=0.5e-3, walls=walls)
    state = dj.run(parts, params, cfg, 5, walls=walls, grow=True, max_overlap=1.0)
    # The seams relax; stop at 1 cm/s, which moves a disc ~10 um per 100 steps (skin/2 = 100 um).
    state = _quench(state.state, params, state.config, n, verbose, still=1e-2)
    return _save(n, seed, state.particles, k * width)


def settled_packing(n: int, seed: int = 0, verbose: bool = True, max_cycles: int = 200):
    """Returns ({"pos", "radius"} float64 numpy, width, height) of a settled bed of n discs.

    The lattice fill falls under gravity at kn = KN_FILL and is relaxed by quenching (cycles
    of 12 ms of motion, after each of which every velocity is set to zero) until the fastest
    particle moves slower than 2 mm/s at the end of a cycle; then the same at kn = KN, where
    the overlaps relax elastically. Cached under ~/.cache/dem-jax (DEM_JAX_CACHE).
    """
    path = CACHE / f"packing_{n}_{seed}.npz"
    if path.exists():
        d = np.load(path)
        return dict(pos=d["pos"], radius=d["radius"]), float(d["width"]), float(d["height"])
    if n in TILED:
        return _tiled(n, seed, verbose)
    width = box_for(n)
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(seed), n, (0.0, 0.0), width, D_MIN, D_MAX, gap=0.02)
    top = float(np.max(parts.pos[:, 1])) + D_MAX
    walls = dj.box_walls((0.0, 0.0), (width, top))
    state = None
    for kn in (KN_FILL, KN):  # fall soft, then stiffen: the overlaps relax elastically
        params = dj.make_params(kn=kn, mu=0.3, eps=0.3)
        cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (width + 1e-3, top + 1e-3),
                             skin=0.5e-3, walls=walls)
        if state is None:
            state = dj.run(parts, params, cfg, 5, walls=walls, grow=True).state
        state = _quench(state, params, cfg, n, verbose, max_cycles)
        parts = state.particles
    return _save(n, seed, state.particles, width)


def _quench(state, params, cfg, n, verbose, max_cycles=200, still=2e-3, cycle_s=0.012, every=10):
    """Cycles of ``cycle_s`` [s] of motion, each followed by zeroing every velocity, until still
    (a line of progress every ``every`` cycles)."""
    cycle_steps = int(round(cycle_s / cfg.dt))
    for cycle in range(max_cycles):
        res = dj.run(state, params, cfg, cycle_steps, grow=True, max_overlap=1.0)
        cfg = res.config
        p = res.state.particles
        vmax = float(np.max(np.linalg.norm(np.asarray(p.vel), axis=1)))
        if verbose and cycle % every == 0:
            print(f"  N={n} kn={float(params.kn):g} quench cycle {cycle}: max speed {vmax:.2e} m/s", flush=True)
        state = res.state.replace(particles=p.replace(vel=p.vel * 0, omega=p.omega * 0))
        if vmax < still:
            break
    return state


def _save(n, seed, p, width, dim=2):
    path = CACHE / (f"packing_{n}_{seed}.npz" if dim == 2 else f"packing3d_{n}_{seed}.npz")
    pos, radius = np.asarray(p.pos, np.float64), np.asarray(p.radius, np.float64)
    height = float(np.max(pos[:, dim - 1] + radius))
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, pos=pos, radius=radius, width=width, height=height)
    os.replace(tmp, path)
    return dict(pos=pos, radius=radius), width, height


# --- 3-D: spheres -----------------------------------------------------------------------------

TILED_3D = {32000: 8000}  # four settled copies side by side (2 x 2 in x, y)
KN_3D = 1e4  # the 3-D benchmark stiffness [N/m]: overlaps of ~0.01 % of d at the bottom of the tallest bed
KN_FILL_3D = 2e2  # the fall: soft and well damped (fewer, longer steps)
QUENCH_CYCLES_3D = 6  # at most; a throughput benchmark needs a bed at rest to a few cm/s, not more


def box_for_3d(n):
    """Side [m] of a square box whose settled bed of n spheres is about as tall as it is wide."""
    d_mean = 0.5 * (D_MIN + D_MAX)
    return float((n * np.pi / 6 * d_mean**3 / 0.58) ** (1 / 3))


def settled_packing_3d(n: int, seed: int = 0, verbose: bool = True):
    """({"pos", "radius"} float64 numpy, side, height) of a settled bed of n spheres
    (diameters uniform in 0.75-1.5 mm) in a square box: a jittered lattice falls at
    kn = KN_FILL_3D (eps = 0.1) and is quenched at KN_3D (2 ms cycles, velocities zeroed after
    each) until the fastest sphere is slower than 2 cm/s, for at most QUENCH_CYCLES_3D cycles.
    Cached under ~/.cache/dem-jax (DEM_JAX_CACHE)."""
    path = CACHE / f"packing3d_{n}_{seed}.npz"
    if path.exists():
        d = np.load(path)
        return dict(pos=d["pos"], radius=d["radius"]), float(d["width"]), float(d["height"])
    if n in TILED_3D:
        return _tiled_3d(n, seed, verbose)
    side = box_for_3d(n)
    rng = np.random.default_rng(seed)
    per_row = int(side // (D_MAX * 1.05))
    layers = -(-n // per_row**2)
    idx = np.array(np.meshgrid(np.arange(per_row), np.arange(per_row), np.arange(layers), indexing="ij")).reshape(3, -1).T[:n]
    pitch = side / per_row
    pos = (idx + 0.5) * pitch + rng.uniform(-0.02, 0.02, idx.shape) * pitch
    radius = rng.uniform(D_MIN, D_MAX, n) / 2
    top = float(pos[:, 2].max()) + D_MAX
    planes = dj.box_planes((0.0, 0.0, 0.0), (side, side, top), open_top=True)
    state = None
    parts = dj.make_spheres(pos, radius)
    for kn, fall in ((KN_FILL_3D, True), (KN_3D, False)):
        params = dj.make_params(kn=kn, mu=0.3, eps=0.1 if fall else 0.3, gravity=(0, 0, -9.81))
        cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3, -1e-3), (side + 1e-3, side + 1e-3, top + 1e-3),
                             skin=0.5e-3, walls=planes, max_neighbors=16)
        if fall:
            fall_steps = int(np.sqrt(2 * top / 9.81) / cfg.dt)
            state = dj.run(parts, params, cfg, fall_steps, walls=planes, grow=True, progress=verbose).state
            continue
        state = _quench(state, params, cfg, n, verbose, QUENCH_CYCLES_3D, still=2e-2, cycle_s=0.002, every=1)
        parts = state.particles
    return _save(n, seed, state.particles, side, dim=3)


def _tiled_3d(n, seed, verbose):
    quarter, side, height = settled_packing_3d(TILED_3D[n], seed, verbose)
    shifts = [(i * side, j * side, 0.0) for i in range(2) for j in range(2)]
    pos = np.concatenate([quarter["pos"] + s for s in shifts])
    parts = dj.make_spheres(pos, np.tile(quarter["radius"], 4))
    planes = dj.box_planes((0.0, 0.0, 0.0), (2 * side, 2 * side, height + D_MAX), open_top=True)
    params = dj.make_params(kn=KN_3D, mu=0.3, eps=0.3, gravity=(0, 0, -9.81))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3,) * 3,
                         (2 * side + 1e-3, 2 * side + 1e-3, height + D_MAX + 1e-3), skin=0.5e-3, walls=planes,
                         max_neighbors=16)
    state = dj.run(parts, params, cfg, 5, walls=planes, grow=True, max_overlap=1.0)
    state = _quench(state.state, params, state.config, n, verbose, QUENCH_CYCLES_3D, still=2e-2, cycle_s=0.002, every=1)
    return _save(n, seed, state.particles, 2 * side, dim=3)
