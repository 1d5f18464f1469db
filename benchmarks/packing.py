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


def settled_packing(n: int, seed: int = 0, settle_steps: int = 6000, verbose: bool = True):
    """Returns (Particles float64 numpy dict, width, height) of a settled bed of n discs."""
    path = CACHE / f"packing_{n}_{seed}.npz"
    if path.exists():
        d = np.load(path)
        return dict(pos=d["pos"], radius=d["radius"]), float(d["width"]), float(d["height"])
    width = box_for(n)
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(seed), n, (0.0, 0.0), width, D_MIN, D_MAX, gap=0.02)
    top = float(np.max(parts.pos[:, 1])) + D_MAX
    params = dj.make_params(kn=KN, mu=0.3, eps=0.3)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (width + 1e-3, top + 1e-3), rebuild_every=5, skin=0.5e-3)
    walls = dj.box_walls((0.0, 0.0), (width, top))
    if verbose:
        print(f"settling N={n} for {settle_steps} steps ...", flush=True)
    res = dj.run(parts, params, cfg, settle_steps, walls=walls, grow=True)
    # then damp the remaining motion with high dissipation until it is nearly still
    params2 = dj.make_params(kn=KN, mu=0.3, eps=0.05)
    for _ in range(20):
        res = dj.run(res.state, params2, res.config, settle_steps // 2, grow=True)
        vmax = float(np.max(np.linalg.norm(np.asarray(res.state.particles.vel), axis=1)))
        if verbose:
            print(f"  settling: max speed {vmax:.2e} m/s", flush=True)
        if vmax < 1e-3:
            break
    p = res.state.particles
    pos, radius = np.asarray(p.pos, np.float64), np.asarray(p.radius, np.float64)
    height = float(np.max(pos[:, 1] + radius))
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, pos=pos, radius=radius, width=width, height=height)
    os.replace(tmp, path)
    return dict(pos=pos, radius=radius), width, height
