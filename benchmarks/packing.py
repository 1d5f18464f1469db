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


def _quench(state, params, cfg, n, verbose, max_cycles=200, still=2e-3):
    """Cycles of ~12 ms of motion, each followed by zeroing every velocity, until still."""
    cycle_steps = int(round(0.012 / cfg.dt))
    for cycle in range(max_cycles):
        res = dj.run(state, params, cfg, cycle_steps, grow=True, max_overlap=1.0)
        cfg = res.config
        p = res.state.particles
        vmax = float(np.max(np.linalg.norm(np.asarray(p.vel), axis=1)))
        if verbose and cycle % 10 == 0:
            print(f"  N={n} kn={float(params.kn):g} quench cycle {cycle}: max speed {vmax:.2e} m/s", flush=True)
        state = res.state.replace(particles=p.replace(vel=p.vel * 0, omega=p.omega * 0))
        if vmax < still:
            break
    return state


def _save(n, seed, p, width):
    path = CACHE / f"packing_{n}_{seed}.npz"
    pos, radius = np.asarray(p.pos, np.float64), np.asarray(p.radius, np.float64)
    height = float(np.max(pos[:, 1] + radius))
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, pos=pos, radius=radius, width=width, height=height)
    os.replace(tmp, path)
    return dict(pos=pos, radius=radius), width, height
