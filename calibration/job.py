"""The calibration job: fit contact parameters to an experiment's reference data
(``dem-jax calibrate NAME``; NAME one of :mod:`calibration.experiments`, the main job the
shear tester).

Steps: read the reference; set the experiment's protocol to its conditions; prepare an
ensemble of samples (particle sets from keys 0..M-1); fit from each start (multi-start) and
keep the lowest-loss iterate: Adam on the model's tangent where it has one (the shear
tester), else Gauss-Newton on secants (:func:`calibration.fit.fit_secant`); around the iterate
take central differences of the ensemble mean and polish the estimate by Gauss-Newton steps on
the response surfaces they define, until a step stays well inside its surface
(calibration.fit.polish_until_inside; ``--no-polish`` keeps the iterate), with a larger
ensemble for these last evaluations when ``refine_members`` is set (the loop's few samples
find the neighbourhood, the many fix the estimate: their count sets its precision); take
the sandwich covariance from the last finite-difference Jacobian (unbiased; the AD one has a
finite memory) and the conditions' correlated errors, and write a sensitivity report over
every parameter of the model. Outputs in ``out``: result.json, history.h5, fit.png,
convergence.png and the experiment's own figures (the shear tester's shear_trace.png); each
is written to a temporary name and renamed, result.json last, so an interrupted run leaves no
result file.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import time
from pathlib import Path
from typing import Optional

import jax
import numpy as np

from dem_jax import plot
from dem_jax.io import check_writable, write_json

from . import experiments
from . import fit as fitting
from .model import Experiment
from .reference import ReferenceData, load_reference
from .transforms import ParameterSpace


@dataclasses.dataclass(frozen=True)
class JobSettings:
    """What the job runs. ``experiment`` and ``dim`` name it (:mod:`calibration.experiments`);
    ``setup``: its protocol (None: the experiment's default). ``quick``: the reduced smoke
    version (smaller sample, ``quick_members`` members, one start, few iterations): it checks the pipeline,
    its numbers are not a calibration."""

    fit: tuple = ("mu",)
    starts: tuple = ({"mu": 0.4}, {"mu": 1.0})
    members: int = 6
    fit_settings: fitting.FitSettings = fitting.FitSettings()
    experiment: str = "shear-tester"
    dim: int = 2
    setup: Optional[object] = None
    seed: int = 0
    sensitivity: bool = True
    polish: bool = True  # final Gauss-Newton steps on the secants' response surfaces (fit.polish_until_inside)
    polish_steps: int = 3  # at most
    refine_members: int = 0  # > members: the secant, polish and covariance use this larger ensemble

    @property
    def spec(self) -> Experiment:
        return experiments.get(self.experiment, self.dim)

    @property
    def protocol(self):
        """The setup, or the experiment's default."""
        return self.setup if self.setup is not None else self.spec.setup(False)

    @classmethod
    def quick(cls, fit=None, starts=None, dim: int = 2, experiment: str = "shear-tester") -> "JobSettings":
        spec = experiments.get(experiment, dim)
        setup = spec.setup(True)
        fit = tuple(fit or _default_fit(spec))
        check_fit(spec, fit)
        return cls(
            fit=fit, starts=tuple(starts or ({n: spec.starts(n, setup)[0] for n in fit},)), members=spec.quick_members,
            fit_settings=fitting.FitSettings(max_iterations=8, learning_rate=0.3), experiment=experiment, dim=dim,
            setup=setup, sensitivity=False,
        )

    @classmethod
    def full(cls, fit=None, starts=None, members=6, iterations=12, dim: int = 2,
             experiment: str = "shear-tester") -> "JobSettings":
        spec = experiments.get(experiment, dim)
        setup = spec.setup(False)
        fit = tuple(fit or _default_fit(spec))
        check_fit(spec, fit)
        if starts is None:
            starts = tuple({n: spec.starts(n, setup)[i] for n in fit} for i in range(2))
        return cls(fit=fit, starts=tuple(starts), members=members, experiment=experiment, dim=dim, setup=setup,
                   fit_settings=fitting.FitSettings(max_iterations=iterations))


def _default_fit(spec: Experiment) -> tuple:
    """What a job fits when not told: the required parameters, or the first the experiment has."""
    return spec.required or spec.parameters[:1]


def check_fit(spec: Experiment, fit, starts=()) -> ParameterSpace:
    """The parameter space of ``fit`` for ``spec``; ValueError naming the experiment and its
    parameters for a name it does not have, a required one left out or a start that does not
    match."""
    unknown = [n for n in fit if n not in spec.parameters]
    if unknown:
        raise ValueError(f"{spec.label}: unknown parameter(s) {unknown}; this experiment can fit "
                         f"{list(spec.parameters)}")
    space = ParameterSpace.of(fit)
    missing = [n for n in spec.required if n not in space.names]
    if missing:
        raise ValueError(f"fit={list(fit)}: {spec.required_reason or f'{missing} must be fitted'}")
    for s in starts:
        space.to_unconstrained(s)  # names and ranges checked before any simulation
    return space


def run_job(out, reference=None, settings: JobSettings = JobSettings(), progress: bool = True, log=print) -> dict:
    """Run the calibration and write its files into ``out``; returns the result dict."""
    t0 = time.perf_counter()
    out = Path(out)
    spec = settings.spec
    ref = load_reference(reference or spec.default_reference, spec.format)
    space = check_fit(spec, settings.fit, settings.starts)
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
        setup = spec.with_reference(settings.protocol, ref)
    except ValueError as e:
        raise ValueError(f"{ref.path}: {e}") from None
    cond = ref.format.condition
    log(f"reference {ref.path}: {len(ref.conditions)} {ref.format.row_name}s, {cond.name} = "
        + ", ".join(f"{c:g}" for c in ref.conditions) + cond.suffix)
    log(f"preparing {settings.members} samples of {spec.describe(setup)}")
    model = spec.model(setup, _keys(settings.seed, settings.members), space, progress=progress)

    bar = None
    total = settings.fit_settings.max_iterations * len(settings.starts)
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc="calibrate", unit="it")
    records = []
    scale, _ = fitting.start_scale(model, ref, space.to_unconstrained(settings.starts[0]))
    history_path = out / "history.h5"
    meta = {"experiment": spec.label, "reference": ref.path, "members": settings.members, "created": _now()}

    def on_iteration(rec):
        if bar is not None:
            vals = model.space.to_physical(rec.u[-1])
            bar.set_postfix({**{k: f"{float(v):.3f}" for k, v in vals.items()}, "loss": f"{rec.loss[-1]:.3g}"})
            bar.update(1)
        fitting.write_history(history_path, records + [rec], space.names, ref, meta)

    loop = fitting.fit_one if spec.tangent else fitting.fit_secant
    try:
        for start in settings.starts:
            rec = loop(model, ref, start, scale, settings.fit_settings, on_iteration, t0)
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
        final = spec.model(setup, _keys(settings.seed, settings.refine_members), space, progress=progress)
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
    # Sandwich covariance of the estimate from the outcomes' correlated errors (model ensemble
    # and reference), inflated by the reduced chi-square when the model does not fit the data
    # within their uncertainties (Birge ratio)
    dof = max(1, len(ref.values) - len(space))
    chi2_red = 2 * loss_best / dof
    dpdu = space.jacobian_diag(u_best)

    def sigmas_of(cov_u):  # physical 1-sigma per parameter
        cov_p = cov_u * max(1.0, chi2_red) * np.outer(dpdu, dpdu)
        return {n: float(math.sqrt(max(cov_p[i, i], 0.0))) for i, n in enumerate(space.names)}

    sigmas = sigmas_of(fitting.sandwich_covariance(jac_fd, scale_best,
                                                   fitting.error_covariance(ev.outcomes, ref.sigma)))
    sigmas_independent = sigmas_of(fitting.covariance(jac_fd, scale_best))
    values = {k: float(v) for k, v in space.to_physical(u_best).items()}

    sensitivity = None
    if settings.sensitivity:
        log("sensitivity: finite differences of the outcomes over every parameter of the model at the fitted point")
        sensitivity = _sensitivity(model, values, scale_best)

    result = {
        "job": spec.label,
        "created": _now(),
        "reference": {"path": ref.path, cond.name: list(ref.conditions), "condition_unit": cond.unit,
                      "labels": list(ref.labels), "values": ref.values.tolist(), "sigma": ref.sigma.tolist(),
                      "meta": ref.meta},
        "fitted": {n: {"value": values[n], "sigma": sigmas[n]} for n in space.names},
        "fixed": {k: float(v) for k, v in model.fixed.items()},
        "tied": model.tied,
        "model": ev.mean.tolist(), "model_sem": ev.sem.tolist(),
        "loss": loss_best, "loss_definition": "1/2 sum ((y - y_ref) / s)^2, s^2 = sigma_ref^2 + sem^2",
        "reduced_chi2": chi2_red,
        "sigma_note": ("sandwich covariance of the weighted least-squares estimate from the finite-difference "
                       "Jacobian and the outcomes' error covariance (calibration.fit.error_covariance: the "
                       "ensemble's, with its correlation between outcomes, plus the reference's), times "
                       "sqrt(reduced_chi2) when that exceeds 1"),
        "sigma_if_independent": sigmas_independent,
        "best_iterate": {"values": {k: float(v) for k, v in space.to_physical(u_iterate).items()}, "loss": loss_iterate},
        "polished": bool(settings.polish),
        "polish_path": [{k: float(v) for k, v in space.to_physical(u).items()} for u in path],
        "estimate_note": ("Gauss-Newton steps from the lowest-loss iterate, each on the response surface of the "
                          "finite-difference evaluations around the current centre, until a step stays within a "
                          "third of the surface (calibration.fit.polish_until_inside)") if settings.polish
                         else "the lowest-loss iterate",
        "jacobian_ad_at_best_iterate": ev_loop.jac_mean.tolist() if ev_loop.jac is not None else None,
        "jacobian_fd": jac_fd.tolist(), "jacobian_fd_se": jac_fd_se.tolist(),
        "iterations": int(sum(len(r.loss) for r in records)),
        "starts": [{"start": r.start, "best_loss": float(min(r.loss)), "iterations": len(r.loss),
                    "best": {k: float(v) for k, v in space.to_physical(r.u[r.best]).items()},
                    "stop_reason": r.stop_reason} for r in records],
        "simulator_calls": None,  # set once the figures are written (the experiment's may run the model)
        "adaptations": list(model.adaptations) + (list(final.adaptations) if final is not model else []),
        "wall_time_s": None,  # set once the figures are written
        "members": settings.members,
        "refine_members": settings.refine_members or None,
        "members_note": ("the fit loop and the sensitivity report use `members` samples; the secant, polish, "
                         "model and uncertainty use `refine_members`") if settings.refine_members
                        else "every stage uses `members` samples",
        "gradient": ({"mode": "forward (jacfwd)", "gradient_memory_steps": model.gradient_memory} if spec.tangent
                     else {"mode": "none: Gauss-Newton on secants (calibration.fit.fit_secant)"}),
        spec.setup_name: _as_dict(setup),
        "units": spec.units(setup),
        "sensitivity": sensitivity,
    }
    result["figures"] = _figures(out, spec, ref, records, space, model, u_best, ev)
    result["simulator_calls"] = model.n_calls + (final.n_calls if final is not model else 0)
    result["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "result.json", result)
    return result


def synthetic_reference(spec: Experiment, setup, truth: dict, members: int, first_key: int = 1000, batch: int = 24,
                        meta=None, log=print) -> ReferenceData:
    """A reference made by our own simulator: the mean of ``spec``'s outcomes over the
    particle sets ``first_key`` .. ``first_key + members - 1`` (others than a job's, which
    start at 0) at the physical parameters ``truth`` (the others at the setup's values), its
    standard error of the mean as sigma; ``batch`` members per vmapped run."""
    keys = [jax.random.key(first_key + i) for i in range(members)]
    space = ParameterSpace.of(tuple(truth))
    u = space.to_unconstrained(truth)
    t0, runs = time.perf_counter(), []
    for first in range(0, len(keys), batch):
        part = keys[first:first + batch]
        runs.append(spec.model(setup, part, space).predict(u).outcomes)
        log(f"{first + len(part)} / {len(keys)} samples, {time.perf_counter() - t0:.0f} s")
    y = np.concatenate(runs)
    mean, sem = fitting.members_mean(y)
    info = {"true_" + k: f"{v:g}" for k, v in truth.items()}
    info["members_std"] = " ".join(f"{v:.4g}" for v in y.std(0, ddof=1))
    info["particle_sets"] = f"jax.random.key({first_key}) .. key({first_key + members - 1})"
    info["sigma"] = f"standard error of the mean over {members} samples"
    return ReferenceData(spec.conditions(setup), mean, sem, {**(meta or {}), **info}, "", spec.format)


def _as_dict(setup) -> dict:
    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return list(v) if isinstance(v, tuple) else v

    return plain(dataclasses.asdict(setup))


def _keys(seed: int, n: int) -> list:
    """The particle sets of an ensemble of n: keys seed .. seed + n - 1 (a larger ensemble
    contains a smaller one's samples)."""
    return [jax.random.key(seed + i) for i in range(n)]


def _sensitivity(model, values: dict, scale) -> list:
    """Finite-difference Jacobian of the ensemble-mean outcomes over every parameter of the
    model (``model.all_values``: the tied ones at their tied values) at the fitted values, 2
    ensemble runs per parameter; the truncated-memory AD Jacobian is biased low
    (calibration.shear), so it is not used here."""
    v = model.all_values(values)
    space = ParameterSpace.of(tuple(v))
    full = model.with_space(space)
    u = space.to_unconstrained(v)
    jac, se = fitting.fd_jacobian(full, u)
    dpdu = space.jacobian_diag(u)[None, :]
    model.n_calls += full.n_calls
    return fitting.sensitivity_report(jac / dpdu, se / dpdu, space.names, v, scale)


def _figures(out, spec: Experiment, ref: ReferenceData, records, space, model, u_best, ev) -> list:
    """fit.png, convergence.png and the experiment's own; the file names."""
    curves = {f"start {i} ({_fmt(r.start)})": (np.asarray(r.outcomes[0]), None) for i, r in enumerate(records)}
    curves[f"fitted ({_fmt(space.to_physical(u_best))})"] = (ev.mean, ev.sem)
    fmt = ref.format
    plot.save(plot.plot_fit(np.asarray(ref.conditions), ref.rows(ref.values), ref.rows(ref.sigma), curves,
                            title=spec.label, xlabel=f"{fmt.condition.doc} [{fmt.condition.unit}]",
                            ylabels=[f"{c.doc} [{c.unit}]" for c in fmt.outcomes]), out / "fit.png")
    hist = [{"loss": r.loss, "params": [[float(v) for v in space.to_physical(u).values()] for u in r.u],
             "label": f"start {i}"} for i, r in enumerate(records)]
    plot.save(plot.plot_convergence(hist, space.names), out / "convergence.png")
    return ["fit.png", "convergence.png"] + list(spec.figures(out, model, u_best))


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
    width = max(len(s) for s in ref["labels"])
    lines.append(f"{'':{width}s}   reference         model")
    for i, label in enumerate(ref["labels"]):
        lines.append(f"{label:{width}s}   {ref['values'][i]:.4g} +- {ref['sigma'][i]:.3g}   "
                     f"{result['model'][i]:.4g} +- {result['model_sem'][i]:.3g}")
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
