"""The main job: calibrate friction against shear-tester data (``dem-jax calibrate shear-tester``).

Steps: read the reference; prepare an ensemble of samples (particle sets from keys 0..M-1);
fit with Adam from each start (multi-start), keep the lowest-loss iterate; around it take
central differences of the ensemble mean and polish the estimate by Gauss-Newton steps on
the response surfaces they define, until a step stays well inside its surface
(calibration.fit.polish_until_inside; ``--no-polish`` keeps the iterate), with a larger
ensemble for these last evaluations when ``refine_members`` is set (the loop's few samples
find the neighbourhood, the many fix the estimate: their count sets its precision); take
the sandwich covariance from the last finite-difference Jacobian (unbiased; the AD one has a
finite memory) and the load states' correlated errors, and write a sensitivity report over
every tester parameter. Outputs in ``out``:
result.json, history.h5, fit.png, convergence.png, shear_trace.png; each is written to a
temporary name and renamed, result.json last, so an interrupted run leaves no result file.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import time
from pathlib import Path

import jax
import numpy as np

from dem_jax import plot
from dem_jax.io import check_writable, write_json
from dem_jax.scenarios import shear_tester as st
from dem_jax.scenarios.shear_cell_3d import ShearCell3D

from . import fit as fitting
from .reference import SEED_REFERENCE, SYNTHETIC_REFERENCE_3D, ReferenceData, load_reference
from .shear import ShearModel
from .transforms import ParameterSpace

SENSITIVITY_PARAMS = ("mu", "mu_wall", "eps", "eps_wall", "kn")


@dataclasses.dataclass(frozen=True)
class JobSettings:
    """What the job runs. ``quick``: the reduced smoke version (smaller sample, 2 members,
    one start, few iterations): it checks the pipeline, its numbers are not a calibration.
    ``tester``: the 2-D tester or the 3-D cell (:class:`~dem_jax.scenarios.shear_cell_3d.ShearCell3D`)."""

    fit: tuple = ("mu",)
    starts: tuple = ({"mu": 0.4}, {"mu": 1.0})
    members: int = 6
    fit_settings: fitting.FitSettings = fitting.FitSettings()
    tester: "st.ShearTester | ShearCell3D" = st.ShearTester()
    seed: int = 0
    sensitivity: bool = True
    polish: bool = True  # final Gauss-Newton steps on the secants' response surfaces (fit.polish_until_inside)
    polish_steps: int = 3  # at most
    refine_members: int = 0  # > members: the secant, polish and covariance use this larger ensemble

    @classmethod
    def quick(cls, fit=("mu",), starts=None, dim: int = 2) -> "JobSettings":
        tester = (st.ShearTester(n_particles=120, width=0.02, stage_shear=0.4e-3, prep_time=0.015) if dim == 2
                  else ShearCell3D(n_particles=150, width=7e-3, stage_shear=0.3e-3, preshear=0.5e-3))
        return cls(
            fit=tuple(fit), starts=tuple(starts or ({n: _default_start(n, tester)[0] for n in fit},)), members=2,
            fit_settings=fitting.FitSettings(max_iterations=8, learning_rate=0.3), tester=tester, sensitivity=False,
        )

    @classmethod
    def full(cls, fit=("mu",), starts=None, members=6, iterations=12, dim: int = 2) -> "JobSettings":
        tester = st.ShearTester() if dim == 2 else ShearCell3D()
        if starts is None:
            starts = tuple({n: _default_start(n, tester)[i] for n in fit} for i in range(2))
        return cls(fit=tuple(fit), starts=tuple(starts), members=members, tester=tester,
                   fit_settings=fitting.FitSettings(max_iterations=iterations))


def _default_start(name, tester):
    """The two default starts of a fitted parameter (kn: half and twice the tester's; the 3-D
    cell's friction from 0.2 and 0.8, either side of its shipped reference's 0.4)."""
    friction = (0.2, 0.8) if tester.dim == 3 else (0.4, 1.0)
    return {"mu": friction, "mu_wall": friction, "eps": (0.3, 0.8), "eps_wall": (0.3, 0.8),
            "kn": (0.5 * tester.kn, 2.0 * tester.kn), "mu_r": (0.05, 0.3)}[name]


def _stage_loads(tester: st.ShearTester, ref: ReferenceData) -> st.ShearTester:
    return dataclasses.replace(tester, loads=tuple(float(v) for v in ref.loads))


def run_job(out, reference=None, settings: JobSettings = JobSettings(), progress: bool = True, log=print) -> dict:
    """Run the calibration and write its files into ``out``; returns the result dict."""
    t0 = time.perf_counter()
    out = Path(out)
    ref = load_reference(reference or (SYNTHETIC_REFERENCE_3D if settings.tester.dim == 3 else SEED_REFERENCE))
    space = ParameterSpace.of(settings.fit)
    if "mu" not in space.names:
        raise ValueError(f"fit={list(settings.fit)}: the particle friction mu must be among the fitted parameters "
                         "(mu_wall, eps, eps_wall, kn can be fitted alongside it)")
    for s in settings.starts:
        space.to_unconstrained(s)  # names and ranges checked before any simulation
    if settings.members < 2:
        raise ValueError(f"members={settings.members}: need at least 2 samples for an uncertainty")
    if settings.polish_steps < 1:
        raise ValueError(f"polish_steps={settings.polish_steps}: must be >= 1 (or polish=False)")
    if settings.refine_members and settings.refine_members <= settings.members:
        raise ValueError(f"refine_members={settings.refine_members}: must exceed members={settings.members} "
                         "(or be 0 for no refinement)")
    try:
        check_writable(out / "result.json")
    except OSError as e:
        raise ValueError(f"out={out}: {e}") from None
    try:
        tester = _stage_loads(settings.tester, ref)
    except ValueError as e:
        raise ValueError(f"{ref.path}: {e}") from None
    log(f"reference {ref.path}: {len(ref.loads)} load states {list(ref.loads)} N")
    kind = ("spheres" if tester.dim == 3 else "discs" if tester.round
            else f"super-ellipses (A = {tester.aspect:g}, n = {tester.sharpness:g})")
    log(f"preparing {settings.members} samples of {tester.n_particles} {kind} "
        f"({tester.n_steps} shear steps each, dt = {tester.dt:.3g} s)")
    fixed = {"eps": tester.eps} if "eps" not in space.names else {}
    model = ShearModel(tester, _keys(settings.seed, settings.members), space, fixed=fixed, progress=progress)

    bar = None
    total = settings.fit_settings.max_iterations * len(settings.starts)
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc="calibrate", unit="it")
    records = []
    scale, _ = fitting.start_scale(model, ref, space.to_unconstrained(settings.starts[0]))
    history_path = out / "history.h5"
    meta = {"reference": ref.path, "members": settings.members, "created": _now()}

    def on_iteration(rec):
        if bar is not None:
            vals = model.space.to_physical(rec.u[-1])
            bar.set_postfix({**{k: f"{float(v):.3f}" for k, v in vals.items()}, "loss": f"{rec.loss[-1]:.3g}"})
            bar.update(1)
        fitting.write_history(history_path, records + [rec], space.names, ref, meta)

    try:
        for start in settings.starts:
            rec = fitting.fit_one(model, ref, start, scale, settings.fit_settings, on_iteration, t0)
            records.append(rec)
            fitting.write_history(history_path, records, space.names, ref, meta)
    finally:
        if bar is not None:
            bar.close()

    best_rec = min(records, key=lambda r: min(r.loss))
    u_iterate = best_rec.u[best_rec.best]
    ev_loop = ev_iterate = best_rec.best_evaluation  # computed by the loop; not run again
    final = model  # the ensemble of the estimate and its uncertainty
    if settings.refine_members:
        log(f"refine: preparing {settings.refine_members} samples for the secant, polish and uncertainty")
        final = ShearModel(tester, _keys(settings.seed, settings.refine_members), space, fixed=fixed,
                           progress=progress)
        ev_iterate = final.predict(u_iterate)
    scale_iterate = fitting.scale_of(ev_iterate, ref)
    loss_iterate, _ = fitting.chi2(ev_iterate.mean, ref, scale_iterate)
    if settings.polish:  # the final estimate from the secants' response surfaces
        pol = fitting.polish_until_inside(final, u_iterate, ev_iterate, ref, max_steps=settings.polish_steps)
        u_best, ev, sec, path = pol.u, pol.ev, pol.secant, pol.path
        log("polish: " + " -> ".join(_fmt(space.to_physical(u)) for u in path))
    else:
        sec = fitting.secant(final, u_iterate)
        u_best, ev, path = u_iterate, ev_iterate, [u_iterate]
    jac_fd, jac_fd_se = sec.jac, sec.se
    scale_best = fitting.scale_of(ev, ref)
    loss_best, _ = fitting.chi2(ev.mean, ref, scale_best)
    # Sandwich covariance of the estimate from the load states' correlated errors (model
    # ensemble and reference), inflated by the reduced chi-square when the model does not fit
    # the data within their uncertainties (Birge ratio)
    dof = max(1, len(ref.loads) - len(space))
    chi2_red = 2 * loss_best / dof
    dpdu = space.jacobian_diag(u_best)

    def sigmas_of(cov_u):  # physical 1-sigma per parameter
        cov_p = cov_u * max(1.0, chi2_red) * np.outer(dpdu, dpdu)
        return {n: float(math.sqrt(max(cov_p[i, i], 0.0))) for i, n in enumerate(space.names)}

    sigmas = sigmas_of(fitting.sandwich_covariance(jac_fd, scale_best, fitting.error_covariance(ev.nu, ref.sigma)))
    sigmas_independent = sigmas_of(fitting.covariance(jac_fd, scale_best))
    values = {k: float(v) for k, v in space.to_physical(u_best).items()}

    sensitivity = None
    if settings.sensitivity:
        log("sensitivity: finite differences of nu over every tester parameter at the fitted point")
        sensitivity = _sensitivity(model, values, scale_best)

    trace = model.trace(u_best)
    result = {
        "job": "calibrate shear-tester" + (" --dim 3" if tester.dim == 3 else ""),
        "created": _now(),
        "reference": {"path": ref.path, "normal_force_N": list(ref.loads), "nu": ref.nu.tolist(),
                      "nu_sigma": ref.sigma.tolist(), "meta": ref.meta},
        "fitted": {n: {"value": values[n], "sigma": sigmas[n]} for n in space.names},
        "fixed": {k: float(v) for k, v in model.fixed.items()},
        "tied": {"mu_wall": "mu"} if "mu_wall" not in space.names and "mu_wall" not in model.fixed else {},
        "model_nu": ev.mean.tolist(), "model_nu_sem": ev.sem.tolist(),
        "loss": loss_best, "loss_definition": "1/2 sum ((nu - nu_ref) / s)^2, s^2 = sigma_ref^2 + sem^2",
        "reduced_chi2": chi2_red,
        "sigma_note": ("sandwich covariance of the weighted least-squares estimate from the finite-difference "
                       "Jacobian and the load states' error covariance (calibration.fit.error_covariance: the "
                       "ensemble's, with its correlation between load states, plus the reference's), times "
                       "sqrt(reduced_chi2) when that exceeds 1"),
        "sigma_if_independent": sigmas_independent,
        "best_iterate": {"values": {k: float(v) for k, v in space.to_physical(u_iterate).items()}, "loss": loss_iterate},
        "polished": bool(settings.polish),
        "polish_path": [{k: float(v) for k, v in space.to_physical(u).items()} for u in path],
        "estimate_note": ("Gauss-Newton steps from the lowest-loss iterate, each on the response surface of the "
                          "finite-difference evaluations around the current centre, until a step stays within a "
                          "third of the surface (calibration.fit.polish_until_inside)") if settings.polish
                         else "the lowest-loss iterate",
        "jacobian_ad_at_best_iterate": ev_loop.jac_mean.tolist(), "jacobian_fd": jac_fd.tolist(),
        "jacobian_fd_se": jac_fd_se.tolist(),
        "iterations": int(sum(len(r.loss) for r in records)),
        "starts": [{"start": r.start, "best_loss": float(min(r.loss)), "iterations": len(r.loss),
                    "best": {k: float(v) for k, v in space.to_physical(r.u[r.best]).items()},
                    "stop_reason": r.stop_reason} for r in records],
        "simulator_calls": model.n_calls + (final.n_calls if final is not model else 0),
        "adaptations": list(model.adaptations) + (list(final.adaptations) if final is not model else []),
        "wall_time_s": None,  # set once the figures are written
        "members": settings.members,
        "refine_members": settings.refine_members or None,
        "members_note": ("the fit loop and the sensitivity report use `members` samples; the secant, polish, "
                         "model_nu and uncertainty use `refine_members`") if settings.refine_members
                        else "every stage uses `members` samples",
        "gradient": {"mode": "forward (jacfwd)", "gradient_memory_steps": model.gradient_memory},
        "tester": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(tester).items()},
        "units": ("forces in N on spheres" if tester.dim == 3 else "forces in N on discs of length tester.depth")
                 + "; nu dimensionless",
        "sensitivity": sensitivity,
    }
    _figures(out, ref, records, space, model, u_best, ev, trace, tester)
    result["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "result.json", result)
    return result


def _keys(seed: int, n: int) -> list:
    """The particle sets of an ensemble of n: keys seed .. seed + n - 1 (a larger ensemble
    contains a smaller one's samples)."""
    return [jax.random.key(seed + i) for i in range(n)]


def _sensitivity(model: ShearModel, values: dict, scale) -> list:
    """Finite-difference Jacobian of the ensemble-mean nu over all tester parameters at the
    fitted values (mu_wall and eps_wall at their tied values), 2 ensemble runs per parameter;
    the truncated-memory AD Jacobian is biased low (calibration.shear), so it is not used here."""
    v = {"eps": model.tester.eps, "kn": model.tester.kn}
    v.update(model.fixed)
    v.update(values)
    v.setdefault("mu_wall", v["mu"])
    v.setdefault("eps_wall", v["eps"])
    names = SENSITIVITY_PARAMS
    if model.tester.mu_r is not None:  # a tester with rolling resistance
        v.setdefault("mu_r", model.tester.mu_r)
        names = names + ("mu_r",)
    space = ParameterSpace.of(names)
    full = model.with_space(space)
    u = space.to_unconstrained(v)
    jac, se = fitting.fd_jacobian(full, u)
    dpdu = space.jacobian_diag(u)[None, :]
    model.n_calls += full.n_calls
    return fitting.sensitivity_report(jac / dpdu, se / dpdu, space.names, v, scale)


def _figures(out, ref, records, space, model, u_best, ev, trace, tester):
    start_ev = [np.asarray(r.nu[0]) for r in records]
    curves = {f"start {i} ({_fmt(r.start)})": (start_ev[i], None) for i, r in enumerate(records)}
    curves[f"fitted ({_fmt(space.to_physical(u_best))})"] = (ev.mean, ev.sem)
    plot.save(plot.plot_fit(np.asarray(ref.loads), ref.nu, ref.sigma, curves,
                            title="shear tester calibration" + (" (3-D cell)" if tester.dim == 3 else "")),
              out / "fit.png")
    hist = [{"loss": r.loss, "params": [[float(v) for v in space.to_physical(u).values()] for u in r.u],
             "label": f"start {i}"} for i, r in enumerate(records)]
    plot.save(plot.plot_convergence(hist, space.names), out / "convergence.png")
    disp = trace["time"] * tester.shear_speed * 1e3
    edges = np.arange(1, len(tester.loads)) * tester.stage_shear * 1e3
    plot.save(plot.plot_shear_trace(disp, trace["shear"], trace["normal"], edges, load=trace["load"],
                                    title=f"sample 0 at {_fmt(space.to_physical(u_best))}"), out / "shear_trace.png")


def _fmt(values) -> str:
    return ", ".join(f"{k}={float(v):.3f}" for k, v in values.items())


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def summary(result: dict) -> str:
    """The lines the CLI prints at the end."""
    lines = ["fitted:"]
    for n, fv in result["fitted"].items():
        lines.append(f"  {n} = {fv['value']:.3f} +- {fv['sigma']:.3f}")
    if result.get("polished"):
        it = result["best_iterate"]
        steps = len(result.get("polish_path", [None, None])) - 1
        lines.append(f"  (polished in {steps} Gauss-Newton step{'s' if steps != 1 else ''} from the lowest-loss "
                     f"iterate {_fmt(it['values'])}, loss {it['loss']:.3g})")
    ref = result["reference"]
    lines.append("normal force [N]   nu reference      nu model")
    for i, load in enumerate(ref["normal_force_N"]):
        lines.append(f"{load:16.4g}   {ref['nu'][i]:.3f} +- {ref['nu_sigma'][i]:.3f}   "
                     f"{result['model_nu'][i]:.3f} +- {result['model_nu_sem'][i]:.3f}")
    lines.append(f"loss {result['loss']:.3g} (reduced chi-square {result['reduced_chi2']:.2g}); {result['iterations']} "
                 f"iterations, {result['simulator_calls']} simulator runs, {result['wall_time_s']:.0f} s")
    if result.get("sensitivity"):
        lines.append("sensitivity (sigma a parameter would get from this test alone, others known):")
        for row in result["sensitivity"]:
            slope = "significant slope" if row["significant"] else "slope within the chaotic scatter"
            lines.append(f"  {row['parameter']:8s} = {row['value']:.4g}: sigma_alone {row['sigma_alone']:.3g} "
                         f"({100 * row['relative_sigma_alone']:.0f} %), {slope} -> "
                         f"{'identifiable' if row['identifiable'] else 'not identifiable'} by this test")
    return "\n".join(lines)
