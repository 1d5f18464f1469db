"""How well does a run recover the restitution it was set with, at every collision phase?

For each eps and each number of steps per collision n_c, head-on collisions whose contact
begins at evenly spaced fractions of a step (--phases of them, each collision lasting the same
time, so that one compiled run serves every case of an n_c); prints the largest and the mean
relative error of the recovered eps, the worst phase, the share of phases more than 1 % off
and the largest error of the contact duration against t_c.

    python experiments/restitution_phase.py [--steps 25 50] [--eps 0.1 0.3 0.5 0.8 0.95] [--phases 64]
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from dem_jax.scenarios.collision import two_discs  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, nargs="+", default=[25, 50])
    ap.add_argument("--eps", type=float, nargs="+", default=[0.1, 0.3, 0.5, 0.8, 0.95])
    ap.add_argument("--mass-ratio", type=float, default=1.0)
    ap.add_argument("--phases", type=int, default=64, help="collision phases per case")
    args = ap.parse_args(argv)
    print(f"{'n_c':>4} {'eps':>5} {'max |e err|':>11} {'mean e err':>10} {'worst phase':>11} {'> 1 % off':>9} "
          f"{'max |t_c err|':>13}")
    phases = np.arange(args.phases) / args.phases
    for n_c in args.steps:
        for eps in args.eps:
            out = [two_discs(eps, args.mass_ratio, steps_per_collision=n_c, gap_steps=2 + ph, contact_time=5e-4)
                   for ph in phases]
            e_err = np.array([e / eps - 1 for e, _ in out])
            t_err = np.array([t - 1 for _, t in out])
            worst = phases[np.argmax(np.abs(e_err))]
            print(f"{n_c:>4} {eps:>5} {np.max(np.abs(e_err)):>11.2%} {np.mean(e_err):>+10.2%} {worst:>11.3f} "
                  f"{np.mean(np.abs(e_err) > 0.01):>9.0%} {np.max(np.abs(t_err)):>13.2%}")


if __name__ == "__main__":
    main()
