"""The ``dem-jax`` command.

  dem-jax calibrate EXPERIMENT [--reference FILE] [--out DIR] [--quick] [--fit mu[,mu_wall,...]]
                               [--start mu=0.4[,mu_wall=0.5]] ... [--members M] [--refine-members R] [--iterations N]
                               [--config FILE.toml] [--mu-r R] [--shape A,N] [--dim 2|3]
      EXPERIMENT: shear-tester (the main job), vibrated-bed
  dem-jax run NAME [--config F] [--quick] [--members M] [--seed S] [--out DIR] [--resume] [--frames K] [--dim 3]
      NAME: ball-mill, tumbler, hopper, shear-tester, cutter, shaken-box, conveyor, centrifugal-mill, dragline
      (--dim 3: shear-tester, the cell of spheres; ball-mill and hopper, periodic slices of spheres)
  dem-jax show-config NAME [--quick] [--dim 3 (shear-tester, ball-mill, hopper)]  NAME: a scenario or vibrated-bed
  dem-jax export TRAJECTORY.h5 --format vtk|lammps-dump [--out PATH]
  dem-jax plot TRAJECTORY.h5 [--frame K] [--color species|speed|force] [--out PNG]
  dem-jax plot TRAJECTORY.h5 --animate OUT.mp4|OUT.gif [--every K] [--fps F]
"""

from __future__ import annotations

import argparse
import json
import sys

EXPERIMENTS = ["shear-tester", "vibrated-bed"]  # calibration.experiments.NAMES (not imported: JAX starts later)
SCENARIOS = ["ball-mill", "tumbler", "hopper", "shear-tester", "cutter", "shaken-box", "conveyor", "centrifugal-mill",
             "dragline"]  # dem_jax.scenarios.catalog.SCENARIOS


def _parse_start(text: str) -> dict:
    out = {}
    for item in text.split(","):
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"--start {text!r}: write name=value pairs, e.g. mu=0.4,mu_wall=0.5")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--start {text!r}: {v!r} is not a number") from None
    return out


def _parse_shape(text: str) -> tuple[float, float]:
    from .particles.superellipse import check_ranges

    try:
        aspect, sharpness = (float(v) for v in text.split(","))
        check_ranges(1.0, aspect, sharpness)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"--shape {text!r}: write A,N with A in [0.1, 1] and N in [2, 20] ({e})") from None
    return aspect, sharpness


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be >= 1")
    return v


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dem-jax", description="dem-jax: differentiable DEM of granular flow")
    sub = p.add_subparsers(dest="command", required=True)
    cal = sub.add_parser("calibrate", help="fit contact parameters to reference data")
    cal.add_argument("experiment", choices=EXPERIMENTS, help="the calibration experiment: shear-tester (nu per load "
                     "state: friction), vibrated-bed (h/d and <v^2> per shaking strength: restitution)")
    cal.add_argument("--reference", help="reference data file (CSV or HDF5; default: shear-tester the seed's table, "
                     "with --dim 3 the synthetic 3-D reference calibration/data/shear_synthetic_3d.csv made at mu = "
                     "0.4; vibrated-bed calibration/data/vibrated_bed_synthetic.csv made at eps = 0.7)")
    cal.add_argument("--out", help="output folder (default: results/calibrate-EXPERIMENT)")
    cal.add_argument("--quick", action="store_true", help="reduced smoke version (< 3 min; not a calibration)")
    cal.add_argument("--fit", help="comma-separated parameters to fit (shear-tester: mu, mu_wall, eps, eps_wall, kn, "
                     "mu_r, default mu with the wall friction tied to it; vibrated-bed: eps, mu, default eps)")
    cal.add_argument("--start", type=_parse_start, action="append",
                     help="a start point, e.g. mu=0.4 (repeat for multi-start; default: two starts)")
    cal.add_argument("--members", type=_positive_int, help="samples in the ensemble (default 6; quick 2, vibrated-bed 4)")
    cal.add_argument("--refine-members", type=_positive_int,
                     help="a larger ensemble (> --members) for the final secant, polish and uncertainty: "
                          "their precision grows like its square root (default: none)")
    cal.add_argument("--iterations", type=_positive_int, help="max iterations per start (default 12; quick 8)")
    cal.add_argument("--seed", type=int, default=0, help="first particle-set key (default 0)")
    cal.add_argument("--mu-r", type=float, default=None,
                     help="shear-tester: rolling friction of the tester's particles and walls (contact model linear-rolling): "
                          "the value the samples are prepared with, and the fixed value unless --fit names mu_r "
                          "(default: none)")
    cal.add_argument("--shape", type=_parse_shape, default=None, metavar="A,N",
                     help="shear-tester: the tester's particles as super-ellipses of aspect ratio A in [0.1, 1] and sharpness N "
                          "in [2, 20], e.g. 0.5,4 (default: discs; a shape costs tens of times the run time)")
    cal.add_argument("--config", metavar="FILE.toml",
                     help="the experiment's geometry, particles, contact and protocol from a settings file, with units "
                          "(`dem-jax show-config EXPERIMENT` prints the defaults to start from; keys left out keep "
                          "them, or --quick's; --mu-r and --shape override the file)")
    cal.add_argument("--dim", type=int, choices=[2, 3], default=2,
                     help="shear-tester: 2, the 2-D tester of discs (default); 3, the 3-D cell of spheres "
                          "(dem_jax.scenarios.shear_cell_3d; `dem-jax show-config shear-tester --dim 3` prints its "
                          "settings file; no --shape)")
    cal.add_argument("--no-polish", action="store_true",
                     help="report the lowest-loss iterate, not the Gauss-Newton polish of it (calibration.fit.polish)")
    cal.add_argument("--no-progress", action="store_true", help="no progress bars")
    cal.add_argument("--cores", type=_positive_int,
                     help="CPU cores to run the samples on, one JAX device each, the members sharded over them "
                          "(default: every core this process may use; 1: one device)")
    rn = sub.add_parser("run", help="run a scenario into a folder: trajectory, outcomes, figures (resumable)")
    rn.add_argument("scenario", choices=SCENARIOS)
    rn.add_argument("--config", metavar="FILE.toml", help="the scenario's settings, with units (`dem-jax show-config "
                    "NAME` prints the defaults; keys left out keep them, or --quick's)")
    rn.add_argument("--quick", action="store_true", help="a small, fast version of the scenario (minutes)")
    rn.add_argument("--members", type=_positive_int, default=1, help="realisations (particle sets), run one after "
                    "another; outcomes.json has their mean and standard error (default 1)")
    rn.add_argument("--seed", type=int, default=0, help="the first member's particle-set key (default 0)")
    rn.add_argument("--out", help="output folder (default: results/run-NAME)")
    rn.add_argument("--resume", action="store_true", help="continue the interrupted run in --out (same settings)")
    rn.add_argument("--frames", type=_positive_int, default=50, help="segments per member, each ending with a "
                    "checkpoint and a trajectory frame (default 50)")
    rn.add_argument("--dim", type=int, choices=[2, 3], default=2,
                    help="3: the scenario in 3-D (shear-tester: the cell of spheres, dem_jax.scenarios.shear_cell_3d; "
                         "ball-mill: a periodic slice of spheres, dem_jax.scenarios.ball_mill_3d; hopper: a periodic "
                         "slice of a slot hopper, dem_jax.scenarios.hopper_3d)")
    rn.add_argument("--no-progress", action="store_true", help="no progress bars")
    show = sub.add_parser("show-config", help="print a scenario's settings file (the defaults) to start from")
    show.add_argument("scenario", choices=SCENARIOS + [e for e in EXPERIMENTS if e not in SCENARIOS])
    show.add_argument("--quick", action="store_true", help="the settings of `dem-jax run NAME --quick`")
    show.add_argument("--dim", type=int, choices=[2, 3], default=2,
                      help="3: the 3-D version's settings file (shear-tester: the cell of `calibrate --dim 3`; ball-mill; "
                           "hopper)")
    exp = sub.add_parser("export", help="write an H5MD trajectory for ParaView (VTK) or OVITO / MDAnalysis (LAMMPS dump)")
    exp.add_argument("trajectory", help="an .h5 file written by TrajectoryWriter")
    exp.add_argument("--format", required=True, choices=["vtk", "lammps-dump"])
    exp.add_argument("--out", help="the .pvd or dump file (default: TRAJECTORY with .pvd or .lammpstrj)")
    plo = sub.add_parser("plot", help="draw a frame of an H5MD trajectory (dem_jax.io.trajectory)")
    plo.add_argument("trajectory", help="an .h5 file written by TrajectoryWriter")
    plo.add_argument("--frame", type=int, default=-1, help="frame index (default: the last; negative counts back)")
    plo.add_argument("--color", choices=["species", "speed", "force"], default="species")
    plo.add_argument("--out", help="PNG to write (default: TRAJECTORY with _frameK.png)")
    plo.add_argument("--animate", metavar="MP4_OR_GIF", help="write every frame as an animation instead "
                     "(MP4 needs ffmpeg; without it a GIF is written)")
    plo.add_argument("--every", type=_positive_int, default=1, help="with --animate: every K-th frame")
    plo.add_argument("--fps", type=_positive_int, default=20, help="with --animate: frames per second")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.command == "calibrate":
        return _calibrate(args)
    if args.command == "plot":
        return _plot(args)
    if args.command == "export":
        return _export(args)
    if args.command == "run":
        return _run(args)
    if args.command == "show-config":
        return _show_config(args)
    return 2


def _show_config(args) -> int:
    from .scenarios.catalog import SCENARIOS as CATALOG
    from .scenarios.catalog import SCENARIOS_3D
    from .scenarios.files import settings_text

    if args.dim == 3 and args.scenario not in SCENARIOS_3D:
        print(f"dem-jax show-config: error: --dim 3 is for {', '.join(sorted(SCENARIOS_3D))}; {args.scenario} is 2-D",
              file=sys.stderr)
        return 2
    if args.scenario not in CATALOG or (args.scenario == "shear-tester" and (args.dim == 3 or not args.quick)):
        from calibration import experiments  # a calibration experiment's file

        spec = experiments.get(args.scenario, args.dim)
        print(spec.config_text(spec.setup(args.quick)), end="")
        return 0
    spec = (SCENARIOS_3D if args.dim == 3 else CATALOG)[args.scenario]
    print(settings_text(spec.quick() if args.quick else spec.settings(), spec.schema,
                        f"dem-jax {spec.name}: {spec.summary}"), end="")
    return 0


def _run(args) -> int:
    from .compile_options import use_compilation_cache

    use_compilation_cache()
    from .errors import SimulationError
    from .scenarios.catalog import SCENARIOS, SCENARIOS_3D
    from .scenarios.files import read_settings, settings_text
    from .scenarios.runner import RunFolderError, run_scenario

    if args.dim == 3 and args.scenario not in SCENARIOS_3D:
        print(f"dem-jax run: error: {args.scenario} has no 3-D version; --dim 3 runs {sorted(SCENARIOS_3D)}",
              file=sys.stderr)
        return 2
    spec = (SCENARIOS_3D if args.dim == 3 else SCENARIOS)[args.scenario]
    out = args.out or f"results/run-{spec.name}" + ("-3d" if args.dim == 3 else "")
    try:
        settings = spec.quick() if args.quick else spec.settings()
        if args.config is not None:
            settings = read_settings(args.config, spec.settings, spec.schema, base=settings)
        text = settings_text(settings, spec.schema, f"dem-jax {spec.name}: {spec.summary}")
        result = run_scenario(spec, settings, out, members=args.members, seed=args.seed, frames=args.frames,
                              resume=args.resume, progress=not args.no_progress, settings_text=text)
    except (RunFolderError, ValueError, OSError) as e:
        print(f"dem-jax run {spec.name}: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"dem-jax run {spec.name}: the run failed: {e}\nthe last checkpoint is in {out}; change the settings "
              "and start a new run", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"dem-jax run {spec.name}: interrupted; continue with --resume --out {out}", file=sys.stderr)
        return 130
    print(json.dumps(result.summary.get("mean", {}), indent=1))
    print(f"wrote {out}/outcomes.json, member_*/trajectory.h5, " + ", ".join(str(p) for p in result.figures))
    return 0


def _export(args) -> int:
    from .io.export import export

    try:
        written = export(args.trajectory, args.format, args.out)
    except (OSError, ValueError, KeyError) as e:
        print(f"dem-jax export: error: {args.trajectory}: {e}", file=sys.stderr)
        return 2
    print(f"wrote {written}")
    return 0


def _plot(args) -> int:
    import pathlib

    from . import plot
    from .io.trajectory import read_trajectory

    try:
        tr = read_trajectory(args.trajectory)
    except (OSError, ValueError, KeyError) as e:
        print(f"dem-jax plot: error: {args.trajectory}: {e}", file=sys.stderr)
        return 2
    if tr["shape"] == "sphere":
        print(f"dem-jax plot: error: {args.trajectory} holds a 3-D run; `dem-jax plot` draws 2-D ones: export it "
              "(`dem-jax export TRAJECTORY --format vtk` for ParaView, `lammps-dump` for OVITO)", file=sys.stderr)
        return 2
    n = tr["position"].shape[0] if "position" in tr else 0
    if not -n <= args.frame < n:
        print(f"dem-jax plot: error: --frame {args.frame} is outside the {n} frames of {args.trajectory}", file=sys.stderr)
        return 2
    k = args.frame % n
    try:
        color = plot.frame_color(tr, k, args.color)
    except ValueError as e:
        print(f"dem-jax plot: error: --{e} ({args.trajectory})", file=sys.stderr)
        return 2
    name = pathlib.Path(args.trajectory).name
    if args.animate:
        try:
            written = plot.animate(tr, args.animate, color=args.color, fps=args.fps, every=args.every, title=name)
        except ValueError as e:
            print(f"dem-jax plot: error: {e}", file=sys.stderr)
            return 2
        print(f"wrote {written}")
        return 0
    walls = (tr["walls/a"][k], tr["walls/b"][k], tr["walls/bulge"]) if "walls/a" in tr else None
    fig = plot.plot_snapshot(tr["position"][k], tr["radius"], color, walls, tr["active"], label=plot.COLOR_LABELS[args.color],
                             title=f"{name}: frame {k}, step {int(tr['step'][k])}, t = {tr['time'][k]:.4g} s",
                             shapes=plot.frame_shapes(tr, k))
    out = args.out or str(pathlib.Path(args.trajectory).with_suffix("")) + f"_frame{k}.png"
    plot.save(fig, out)
    print(f"wrote {out}")
    return 0


def _calibrate(args) -> int:
    import dataclasses

    from .compile_options import use_compilation_cache
    from .ensemble import use_cpu_cores

    use_cpu_cores(args.cores)  # before JAX starts
    use_compilation_cache()  # a second run reads its compiled programs back
    from calibration import experiments, job
    from calibration.reference import ReferenceError

    from .scenarios import shear_tester as st

    out = args.out or f"results/calibrate-{args.experiment}"
    try:
        spec = experiments.get(args.experiment, args.dim)
        shear = spec.name == "shear-tester"
        given = [name for name, v in (("--shape", args.shape), ("--mu-r", args.mu_r)) if v is not None]
        if given and not shear:
            raise ValueError(f"{', '.join(given)}: options of shear-tester (its particle shape and rolling "
                             f"friction); {spec.name} has no such setting")
        if args.shape is not None and spec.dim == 3:
            raise ValueError("--shape: the 3-D cell has spheres; drop it or use --dim 2")
        fit = tuple(n.strip() for n in args.fit.split(",") if n.strip()) if args.fit else None
        make = job.JobSettings.quick if args.quick else job.JobSettings.full
        settings = make(fit, args.start, dim=args.dim, experiment=spec.name)
        for s in args.start or ():
            if set(s) != set(settings.fit):
                raise ValueError(f"--start {s}: give a value for each fitted parameter {list(settings.fit)}, "
                                 "and only those")
        setup = settings.setup
        changes = {"seed": args.seed, "polish": not args.no_polish}
        if args.config is not None:
            setup = spec.read_config(args.config, base=setup)
            ignored = st.run_section(args.config) if shear else []
            if ignored:
                print(f"dem-jax calibrate: note: {args.config}: [run] ({', '.join(ignored)}) is for "
                      "`dem-jax run`; the calibration fits the friction and takes its loads from the reference",
                      file=sys.stderr)
        if shear:
            if args.mu_r is not None:
                if not args.mu_r >= 0:
                    raise ValueError(f"--mu-r {args.mu_r}: the rolling friction must be >= 0")
                setup = dataclasses.replace(setup, mu_r=args.mu_r)
            elif "mu_r" in settings.fit and setup.mu_r is None:
                raise ValueError("--fit mu_r needs --mu-r R (or contact.mu_r in --config): the rolling friction the "
                                 "samples are prepared with")
            if args.shape is not None:
                setup = dataclasses.replace(setup, aspect=args.shape[0], sharpness=args.shape[1])
        changes["setup"] = setup
        if args.members is not None:
            if args.members < 2:
                raise ValueError("--members must be >= 2 (the uncertainty needs an ensemble)")
            changes["members"] = args.members
        if args.refine_members is not None:
            changes["refine_members"] = args.refine_members
        if args.iterations is not None:
            changes["fit_settings"] = dataclasses.replace(settings.fit_settings, max_iterations=args.iterations)
        settings = dataclasses.replace(settings, **changes)
        result = job.run_job(out, args.reference, settings, progress=not args.no_progress)
    except (ReferenceError, ValueError) as e:
        print(f"dem-jax calibrate: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dem-jax calibrate: interrupted; no result.json was written (history.h5 holds the iterations done)",
              file=sys.stderr)
        return 130
    print(job.summary(result))
    print(f"wrote {out}/result.json, history.h5, " + ", ".join(result["figures"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
