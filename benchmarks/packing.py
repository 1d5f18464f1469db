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
KN = 1e4
CACHE = pathlib.Path(os.environ.get("DEM_JAX_CACHE", pathlib.Path.home() / ".cache" / "dem-jax"))


def box_for(n):
    width = np.sqrt(n) * 1.2 * D_MAX
    return width


def settled_packing(n: int, seed: int = 0, verbose: bool = True, max_cycles: int = 200):
    """Returns ({"pos", "radius"} float64 numpy, width, height) of a settled bed of n discs.

    The lattice fill falls under gravity and is relaxed by quenching: cycles of 400 steps
    after each of which every velocity is set to zero, until the fastest particle moves
    slower than 2 mm/s at the end of a cycle. Cached under ~/.cache/dem-jax (DEM_JAX_CACHE).
    """
    path = CACHE / f"packing_{n}_{seed}.npz"
    if path.exists():
        d = np.load(path)
        return dict(pos=d["pos"], radius=d["radius"]), float(d["width"]), float(d["height"])
    width = box_for(n)
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(seed), n, (0.0, 0.0), width, D_MIN, D_MAX, gap=0.02)
    top = float(np.max(parts.pos[:, 1])) + D_MAX
    params = dj.make_params(kn=KN, mu=0.3, eps=0.3)
    dt = dj.stable_timestep(parts, params)
    walls = dj.box_walls((0.0, 0.0), (width, top))
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (width + 1e-3, top + 1e-3), rebuild_every=5, skin=0.5e-3, walls=walls)
    state = dj.run(parts, params, cfg, 5, walls=walls, grow=True)
    cfg = state.config
    state = state.state
    for cycle in range(max_cycles):
        res = dj.run(state, params, cfg, 400, grow=True)
        cfg = res.config
        p = res.state.particles
        vmax = float(np.max(np.linalg.norm(np.asarray(p.vel), axis=1)))
        if verbose and cycle % 10 == 0:
            print(f"  N={n} quench cycle {cycle}: max speed {vmax:.2e} m/s", flush=True)
        state = res.state.replace(particles=p.replace(vel=p.vel * 0, omega=p.omega * 0))
        if vmax < 2e-3:
            break
    p = state.particles
    pos, radius = np.asarray(p.pos, np.float64), np.asarray(p.radius, np.float64)
    height = float(np.max(pos[:, 1] + radius))
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, pos=pos, radius=radius, width=width, height=height)
    os.replace(tmp, path)
    return dict(pos=pos, radius=radius), width, height
