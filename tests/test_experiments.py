"""Calibration experiments as plugins: the registry, the generic job on an experiment of the
test's own (an analytic model, no simulation), and the vibrated bed's door checks."""

import dataclasses
import json
import time

import jax
import numpy as np
import pytest

from calibration import experiments
from calibration.job import JobSettings, run_job
from calibration.model import Evaluation, Experiment
from calibration.reference import Column, ReferenceData, ReferenceError, TableFormat, load_reference, save_reference
from calibration.transforms import ParameterSpace
from calibration.vibrated_bed import FORMAT as BED_FORMAT
from calibration.vibrated_bed import BedTest, read_bed_test
from dem_jax import cli

PNG = b"\x89PNG\r\n\x1a\n"


@dataclasses.dataclass(frozen=True)
class Ramp:
    """The toy experiment's protocol: outcomes y = (a + b mu, c + d eps) at each speed."""

    speeds: tuple = (1.0, 2.0, 3.0)
    noise: float = 0.01


class RampModel:
    """Members y_m(mu, eps) = (speed mu, 2 speed eps^2) + fixed member offsets."""

    def __init__(self, ramp, keys, space):
        self.ramp, self.space, self.n_members, self.n_calls = ramp, space, len(keys), 0
        self.offsets = np.linspace(-ramp.noise, ramp.noise, len(keys))
        self.fixed, self.tied, self.adaptations = {}, {}, []

    def all_values(self, values):
        return {"mu": 0.5, "eps": 0.5, **values}

    def with_space(self, space):
        return RampModel(self.ramp, range(self.n_members), space)

    def predict(self, u):
        v = self.all_values(self.space.to_physical(np.asarray(u)))
        s = np.asarray(self.ramp.speeds)
        y = np.stack([s * v["mu"], 2 * s * v["eps"] ** 2], axis=1).ravel()
        self.n_calls += self.n_members
        return Evaluation(np.asarray(u, float), y[None, :] + self.offsets[:, None])


RAMP_FORMAT = TableFormat(
    experiment="ramp test", condition=Column("speed", {"m/s": 1.0}, "belt speed", low=0.0),
    outcomes=(Column("lift", {"mm": 1.0}, "lift"), Column("spread", {"mm": 1.0}, "spread")), row_name="speed",
)


def ramp_experiment(reference_path):
    return Experiment(
        name="ramp", summary="a test double", format=RAMP_FORMAT, default_reference=reference_path,
        parameters=("mu", "eps"), setup=lambda quick=False: Ramp(), conditions=lambda r: r.speeds,
        with_reference=lambda r, ref: dataclasses.replace(r, speeds=ref.conditions),
        model=lambda r, keys, space, progress=False: RampModel(r, keys, space),
        starts=lambda name, r: {"mu": (0.2, 1.2), "eps": (0.2, 0.9)}[name], describe=lambda r: f"ramp at {r.speeds}",
        read_config=lambda path, base: base, config_text=lambda r: "", units=lambda r: "mm",
    )


@pytest.fixture(scope="module")
def ramp(tmp_path_factory):
    path = tmp_path_factory.mktemp("ramp") / "ramp.csv"
    s = np.array([1.0, 2.0])
    truth = np.stack([s * 0.8, 2 * s * 0.6**2], axis=1).ravel()
    save_reference(path, ReferenceData((1.0, 2.0), truth, np.full(4, 0.005), {"true": "mu 0.8, eps 0.6"}, "",
                                       RAMP_FORMAT))
    try:
        return experiments.register(ramp_experiment(path))
    except ValueError:  # registered by an earlier module of the same process
        return experiments.get("ramp")


def test_a_registered_experiment_runs_through_the_generic_job(ramp, tmp_path):
    """The job knows the experiment only through the protocol: it fits mu and eps of the
    reference (made at 0.8, 0.6) by Gauss-Newton on secants (no tangent), polishes, reports
    the sensitivity of every parameter and writes its files."""
    settings = dataclasses.replace(JobSettings.full(("mu", "eps"), experiment="ramp", members=3),
                                   sensitivity=True)
    t0 = time.perf_counter()
    result = run_job(tmp_path, settings=settings, progress=False, log=lambda *_: None)
    assert time.perf_counter() - t0 < 30
    fitted = result["fitted"]
    for name, truth in (("mu", 0.8), ("eps", 0.6)):  # within the secant polish's reach and the reported sigma
        assert fitted[name]["value"] == pytest.approx(truth, abs=5e-3)
        assert abs(fitted[name]["value"] - truth) < 2 * fitted[name]["sigma"]
    assert result["job"] == "calibrate ramp" and result["setup"]["speeds"] == [1.0, 2.0]  # the reference's
    assert result["reference"]["labels"][0] == "lift at speed = 1 m/s" and len(result["model"]) == 4
    assert result["gradient"]["mode"].startswith("none") and result["jacobian_ad_at_best_iterate"] is None
    assert [row["parameter"] for row in result["sensitivity"]] == ["mu", "eps"]
    assert json.loads((tmp_path / "result.json").read_text())["fitted"] == fitted
    for name in result["figures"]:
        assert (tmp_path / name).read_bytes()[:8] == PNG


def test_the_registry_refuses_unknown_names_and_a_second_registration(ramp):
    with pytest.raises(ValueError, match=r"unknown experiment 'tumbler'; the experiments are \['shear-tester'"):
        experiments.get("tumbler")
    with pytest.raises(ValueError, match="vibrated-bed has no 3-D version"):
        experiments.get("vibrated-bed", 3)
    with pytest.raises(ValueError, match="already registered"):
        experiments.register(ramp)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['kn'\]; this experiment can fit \['mu', 'eps'\]"):
        JobSettings.quick(("mu", "kn"), experiment="ramp")


def test_the_command_line_lists_the_shipped_experiments_and_scenarios():
    from dem_jax.scenarios.catalog import SCENARIOS

    assert tuple(cli.EXPERIMENTS) == experiments.NAMES and set(cli.SCENARIOS) == set(SCENARIOS)
    assert all(name in experiments.names() for name in experiments.NAMES)


def test_every_shipped_experiment_reads_its_default_reference_and_settings(tmp_path):
    for spec in (experiments.get(n, d) for n, d in (("shear-tester", 2), ("shear-tester", 3), ("vibrated-bed", 2))):
        ref = load_reference(spec.default_reference, spec.format)
        setup = spec.with_reference(spec.setup(False), ref)
        assert tuple(spec.conditions(setup)) == ref.conditions
        path = tmp_path / f"{spec.name}-{spec.dim}.toml"
        path.write_text(spec.config_text(setup))
        assert spec.read_config(path, spec.setup(True)) == setup  # the file holds every setting


def test_vibrated_bed_reference_rows_and_columns(tmp_path):
    ref = load_reference(experiments.get("vibrated-bed").default_reference, BED_FORMAT)
    assert ref.conditions == (6.0, 10.0, 14.0) and ref.values.shape == (6,)
    assert float(ref.meta["true_eps"]) == 0.7
    h = ref.rows(ref.values)[:, 0]
    assert np.all(np.diff(h) > 0)  # a stronger shaking throws the layer higher
    bad = tmp_path / "bed.csv"
    bad.write_text("gamma [-],h_over_d [-],h_over_d_sigma [-],v2 [m^2/s^2]\n10,11,0.2,0.3\n")
    with pytest.raises(ReferenceError, match=r"missing column\(s\) \['v2_sigma'\]"):
        load_reference(bad, BED_FORMAT)
    bad.write_text("gamma [-],h_over_d [-],h_over_d_sigma [-],v2 [m^2/s^2],v2_sigma [m^2/s^2]\n0.8,11,0.2,0.3,0.01\n")
    with pytest.raises(ReferenceError, match="gamma must be > 1"):
        load_reference(bad, BED_FORMAT)


def test_bed_settings_file_refuses_a_bad_strength(tmp_path):
    path = tmp_path / "bed.toml"
    path.write_text("[shaking]\ngammas = [10, 0.5]\n")
    with pytest.raises(ValueError, match=r"gammas \[10.0, 0.5\]: need at least one, each > 1"):
        read_bed_test(path)
    path.write_text('[shaking]\nfrequency = "40 Hz"\n')
    assert read_bed_test(path).bed.frequency == 40.0 and read_bed_test(path).gammas == BedTest().gammas


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--shape", "0.5,4"], "--shape: options of shear-tester"),
        (["--mu-r", "0.1"], "--mu-r: options of shear-tester"),
        (["--fit", "kn"], "unknown parameter(s) ['kn']; this experiment can fit ['eps', 'mu']"),
        (["--dim", "3"], "vibrated-bed has no 3-D version"),
        (["--start", "mu=0.5"], "give a value for each fitted parameter ['eps']"),
        (["--reference", "calibration/data/shear_seed.csv"], "missing column(s) ['gamma', 'h_over_d'"),
    ],
)
def test_vibrated_bed_bad_arguments_get_clear_errors(tmp_path, capsys, args, needle):
    t0 = time.perf_counter()
    rc = cli.main(["calibrate", "vibrated-bed", "--quick", "--out", str(tmp_path / "out"), "--no-progress", *args])
    assert rc == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.rglob("result.json"))
    assert time.perf_counter() - t0 < 20


@pytest.mark.slow
def test_vibrated_bed_job_recovers_the_restitution_of_its_own_samples(tmp_path):
    """``calibrate vibrated-bed --quick`` against its own four samples at eps = 0.7 (the loss is
    zero there, and jitters by the ensemble's chaotic scatter around it), one shaking strength,
    started at eps = 0.45."""
    spec = experiments.get("vibrated-bed")
    quick = JobSettings.quick(experiment="vibrated-bed")
    space = ParameterSpace.of(["eps"])
    model = spec.model(quick.setup, [jax.random.key(i) for i in range(quick.members)], space)
    ev = model.predict(space.to_unconstrained({"eps": 0.7}))
    path = tmp_path / "ref.csv"
    save_reference(path, ReferenceData(quick.setup.gammas, ev.mean, 0.02 * ev.mean, {"true_eps": "0.7"}, "",
                                       BED_FORMAT))
    rc = cli.main(["calibrate", "vibrated-bed", "--quick", "--reference", str(path), "--start", "eps=0.45",
                   "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 0
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    eps = result["fitted"]["eps"]
    assert result["job"] == "calibrate vibrated-bed" and result["bed"]["gammas"] == [10.0]
    # a few samples over 10 cycles resolve eps to a few hundredths (the ensemble's jitter over the
    # slope of h/d; two gave 0.632 +- 0.039), and the reported sigma says so: the estimate lies within 3 sigma and has covered at
    # least half the way from the start
    err = abs(eps["value"] - 0.7)
    assert err < 3 * eps["sigma"] and err < 0.5 * (0.7 - 0.45), eps
