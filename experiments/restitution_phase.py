"""How well does a run recover the restitution it was set with, at every collision phase?

For each eps and each number of steps per collision n_c, eight head-on collisions whose
contact begins at a different fraction of a step; prints the largest and the mean relative
error of the recovered eps and of the contact duration against t_c.

    python experiments/restitution_phase.py [--steps 25 50] [--eps 0.1 0.3 0.5 0.8 0.95]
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
    args = ap.parse_args(argv)
    print(f"{'n_c':>4} {'eps':>5} {'max |e err|':>11} {'mean e err':>10} {'worst phase':>11} {'max |t_c err|':>13}")
    for n_c in args.steps:
        for eps in args.eps:
            phases = np.linspace(0, 1, 9)[:-1]
            out = [two_discs(eps, args.mass_ratio, steps_per_collision=n_c, gap_steps=2 + ph) for ph in phases]
            e_err = np.array([e / eps - 1 for e, _ in out])
            t_err = np.array([t - 1 for _, t in out])
            worst = phases[np.argmax(np.abs(e_err))]
            print(f"{n_c:>4} {eps:>5} {np.max(np.abs(e_err)):>11.2%} {np.mean(e_err):>+10.2%} {worst:>11.3f} {np.max(np.abs(t_err)):>13.2%}")


if __name__ == "__main__":
    main()
