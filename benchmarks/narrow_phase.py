"""Accuracy and cost of the super-ellipse narrow phase against a brute-force reference.

For each (A, n) it draws random contact poses (dem_jax.particles.superellipse.
random_contact_poses), finds the overlap and the normal with the narrow phase at several
(start directions, Newton steps) and with the brute-force reference (each boundary sampled
densely, every direction searched), and prints the worst overlap error as a fraction of the
smaller semi-minor axis, the worst normal error in degrees, how many pairs the narrow phase
flags as unconverged, and how many pairs are ambiguous (a second local minimum within the
tolerance, where the normal may legitimately differ). It then times the narrow phase per
pair on this machine.

    python benchmarks/narrow_phase.py [--pairs 1000] [--points 2000]
"""

from __future__ import annotations

import argparse
import itertools
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from dem_jax.particles import superellipse as se  # noqa: E402

SETTINGS = ((8, 12), (8, 16), (8, 24))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=1000)
    ap.add_argument("--points", type=int, default=2000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'A':>4} {'n':>4} {'starts':>6} {'steps':>5} {'max |d_err|/b':>13} {'max angle':>9} "
          f"{'> 1 deg':>7} {'ambig.':>6} {'unconv.':>7}")
    for aspect, n in itertools.product((1.0, 0.5, 0.2), (2.0, 4.0, 10.0)):
        si, sj, dx, dy = se.random_contact_poses(rng, aspect, n, args.pairs)
        ref = np.array([se.reference_overlap([s[k] for s in si], [s[k] for s in sj], dx[k], dy[k], args.points)
                        for k in range(args.pairs)])
        b = np.minimum(si[1], sj[1])
        ambiguous = (ref[:, 3] - ref[:, 0]) < 1e-3 * b
        for starts, steps in SETTINGS:
            ov, nx, ny, ok = (np.asarray(v) for v in jax.jit(se.pair_overlap, static_argnums=(4, 5))(si, sj, dx, dy, starts, steps))
            err = np.abs(ov - ref[:, 0]) / b
            ang = np.degrees(np.arccos(np.clip(nx * ref[:, 1] + ny * ref[:, 2], -1, 1)))
            print(f"{aspect:4.1f} {n:4.0f} {starts:6d} {steps:5d} {err.max():13.2e} {ang[~ambiguous].max():9.3f} "
                  f"{int(np.sum(ang > 1)):7d} {int(ambiguous.sum()):6d} {int(np.sum(~ok)):7d}")
    print("\ncost on this machine (float64 and float32, 100 000 pairs, A = 0.5, n = 4):")
    for dtype in (np.float64, np.float32):
        si, sj, dx, dy = se.random_contact_poses(rng, 0.5, 4.0, 100_000)
        cast = lambda t: tuple(np.asarray(v, dtype) for v in t)
        si, sj, dx, dy = cast(si), cast(sj), np.asarray(dx, dtype), np.asarray(dy, dtype)
        for starts, steps in SETTINGS:
            fn = jax.jit(lambda *x, s=starts, k=steps: se.pair_overlap(*x, s, k)[0])
            fn(si, sj, dx, dy).block_until_ready()
            t0 = time.perf_counter()
            for _ in range(5):
                fn(si, sj, dx, dy).block_until_ready()
            per = (time.perf_counter() - t0) / 5 / 100_000
            print(f"  {np.dtype(dtype).name}: starts {starts:2d}, steps {steps:2d}: {per * 1e9:7.1f} ns per pair")


if __name__ == "__main__":
    main()
