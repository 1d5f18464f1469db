"""The main job finds the friction a reference was made at.

The reference is the job's own quick ensemble (the quick tester, particle sets 0 and 1) run at
mu = 0.7: its loss is zero there, so a job started at mu = 1.0 must come back near 0.7 whatever the
scatter between particle sets (the two samples' nu is rough in mu, so within 0.05, not exactly). Recovery against other particle sets, where that scatter sets the
precision, is a study of tens of minutes (the synthetic-reference rows of docs/calibration.md)."""

import dataclasses
import json

import numpy as np
import pytest

from calibration.job import JobSettings, _keys
from calibration.reference import SYNTHETIC_REFERENCE, ReferenceData, load_reference, save_reference
from calibration.shear import SHEAR_TESTER, ShearModel
from calibration.transforms import ParameterSpace
from dem_jax import cli

TRUE_MU = 0.7


@pytest.mark.slow
def test_main_job_recovers_the_friction_of_its_own_samples(tmp_path):
    quick = JobSettings.quick()
    loads = load_reference(SYNTHETIC_REFERENCE)
    tester = SHEAR_TESTER.with_reference(quick.setup, loads)
    space = ParameterSpace.of(["mu"])
    model = ShearModel(tester, _keys(quick.seed, quick.members), space, fixed={"eps": tester.eps}, progress=False)
    ev = model.predict(space.to_unconstrained({"mu": TRUE_MU}))
    path = tmp_path / "ref.csv"
    # an uncertainty like the shipped references' (the two samples' own is not an estimate of it)
    save_reference(path, ReferenceData(conditions=loads.conditions, values=np.asarray(ev.mean), sigma=np.full(len(loads.conditions), 0.01),
                                       meta={"true_mu": TRUE_MU}))
    rc = cli.main(["calibrate", "shear-tester", "--quick", "--reference", str(path), "--start", "mu=1.0",
                   "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 0
    fitted = json.loads((tmp_path / "out" / "result.json").read_text())["fitted"]["mu"]
    err = abs(fitted["value"] - TRUE_MU)
    assert err < 2 * fitted["sigma"], fitted  # the reported uncertainty covers the truth
    assert err < 0.05, fitted


@pytest.mark.slow
def test_3d_job_recovers_the_friction_of_its_own_samples(tmp_path):
    """The same for the 3-D cell (``calibrate --dim 3 --quick``): its own two samples at mu = 0.4
    under two loads, the job started at mu = 0.15."""
    true_mu = 0.4
    quick = JobSettings.quick(dim=3)
    tester = dataclasses.replace(quick.setup, loads=(2.0, 1.0))
    space = ParameterSpace.of(["mu"])
    model = ShearModel(tester, _keys(quick.seed, quick.members), space, fixed={"eps": tester.eps}, progress=False)
    ev = model.predict(space.to_unconstrained({"mu": true_mu}))
    path = tmp_path / "ref.csv"
    save_reference(path, ReferenceData(conditions=tester.loads, values=np.asarray(ev.mean), sigma=np.full(2, 0.01),
                                       meta={"true_mu": true_mu}))
    rc = cli.main(["calibrate", "shear-tester", "--dim", "3", "--quick", "--reference", str(path), "--start",
                   "mu=0.15", "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 0
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    fitted = result["fitted"]["mu"]
    assert result["job"] == "calibrate shear-tester --dim 3"
    err = abs(fitted["value"] - true_mu)
    assert err < 2 * fitted["sigma"], fitted  # the reported uncertainty covers the truth
    assert err < 0.05, fitted
