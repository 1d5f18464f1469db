"""Joint calibration of mu and eps against two experiments at once, on synthetic references.

Experiments (calibration.joint.Target):
- the shear tester of the main job at its quick scale (nu at 400, 300, 200, 100 N): mu;
- a vibrated bed (dem_jax/scenarios/vibrated_bed.py), its expansion h/d and mean squared
  speed <v^2>: eps.
References are made by our simulator at known (mu*, eps*) = (0.5, 0.7) two ways:
- "matched": on the fit's own particle sets (common random numbers: the loss is exactly
  zero at the truth, so the run tests the loop, the transforms, the weighting and the
  finite-difference Jacobian without the ensemble noise), and
- "independent": on other particle sets, as a laboratory measurement would be (the
  recovery error then includes the two ensembles' noise; compare it with the fit's sigma).
Each is fitted from two starts, each at least 0.2 away from the truth in both parameters.

    python experiments/joint_calibration.py              # 6 members, 2 references x 2 starts, ~35 min
    python experiments/joint_calibration.py --quick      # 3 members, 3 iterations, ~6 min: checks the pipeline, not a recovery

Writes results/joint/{joint.json, paths.png, history_<reference>_<start>.h5}.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax

from calibration.job import JobSettings
from calibration.joint import JointSettings, Target, fit_joint, write_history
from calibration.shear import ShearModel
from calibration.transforms import ParameterSpace
from calibration.vibrated_bed import VibratedBedModel
from dem_jax import plot
from dem_jax.ensemble import use_cpu_cores
from dem_jax.io import write_json
from dem_jax.scenarios import vibrated_bed as vb

TRUTH = {"mu": 0.5, "eps": 0.7}
STARTS = ({"mu": 0.8, "eps": 0.9}, {"mu": 0.3, "eps": 0.45})


def models(keys, space):
    return (ShearModel(JobSettings.quick().setup, keys, space), VibratedBedModel(vb.VibratedBed(), keys, space))


def references(shear, bed, space):
    u = space.to_unconstrained(TRUTH)
    ev_s, ev_b = shear.predict(u), bed.predict(u)
    return (ev_s.mean, ev_s.sem), (ev_b.mean, ev_b.sem)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--members", type=int, default=6)
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--references", default="matched,independent", help="which references to fit")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/joint")
    args = ap.parse_args()
    use_cpu_cores()  # members side by side, one per core
    members, iterations = (3, 3) if args.quick else (args.members, args.iterations)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    space = ParameterSpace.of(["mu", "eps"])
    t0 = time.perf_counter()
    shear, bed = models([jax.random.PRNGKey(k) for k in range(members)], space)
    other = models([jax.random.PRNGKey(1000 + k) for k in range(members)], space) if "independent" in args.references \
        else None
    wanted = args.references.split(",")
    refs = {"matched": lambda: references(shear, bed, space), "independent": lambda: references(*other, space)}
    refs = {k: refs[k]() for k in wanted}
    print(f"prepared {members} members per experiment and the references in {time.perf_counter() - t0:.0f} s")
    data = {"truth": TRUTH, "members": members, "fits": [], "references": {}}
    paths = {}
    for name, ((nu, nu_sem), (h, h_sem)) in refs.items():
        data["references"][name] = {"nu": nu.tolist(), "nu_sem": nu_sem.tolist(), "h": h.tolist(), "h_sem": h_sem.tolist()}
        targets = [Target("shear", shear, nu, nu_sem, labels=("400 N", "300 N", "200 N", "100 N")),
                   Target("vibrated_bed", bed, h, h_sem, labels=("h/d", "<v^2>"), units="mean diameters; m^2/s^2")]
        for i, start in enumerate(STARTS):
            fit = fit_joint(targets, space, start, JointSettings(max_iterations=iterations),
                            on_iteration=lambda h: print(f"  {name} start {i}: it {h['iteration']} "
                                                         f"{h['values']} loss {h['loss']:.3g}", flush=True))
            err = {k: fit.values[k] - TRUTH[k] for k in TRUTH}
            print(f"{name} from {start}: {fit.values} +- {fit.sigma}, error {err}, {fit.stop_reason}, "
                  f"{fit.runs} ensemble runs, {fit.wall_time:.0f} s", flush=True)
            write_history(out / f"history_{name}_{i}.h5", fit, targets, {"reference": name, "start": str(start)})
            paths[f"{name}, start {i}"] = [[h["values"]["mu"], h["values"]["eps"]] for h in fit.history]
            data["fits"].append({
                "reference": name, "start": start, "values": fit.values, "sigma": fit.sigma, "error": err,
                "within_0.03": bool(all(abs(v) < 0.03 for v in err.values())), "stop_reason": fit.stop_reason,
                "ensemble_runs": fit.runs, "wall_time": fit.wall_time,
                "information": {k: v.tolist() for k, v in fit.information.items()},
                "path": paths[f"{name}, start {i}"]})
    write_json(out / "joint.json", data)
    plot.save(plot.plot_parameter_paths(paths, truth=(TRUTH["mu"], TRUTH["eps"]),
                                        title="joint fit: shear tester + vibrated bed"), out / "paths.png")
    for f in data["fits"]:
        print(f"{f['reference']:12s} start {f['start']}: mu {f['values']['mu']:.3f} +- {f['sigma']['mu']:.3f}, "
              f"eps {f['values']['eps']:.3f} +- {f['sigma']['eps']:.3f}, within 0.03: {f['within_0.03']}")


if __name__ == "__main__":
    main()
