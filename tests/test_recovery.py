"""Must-show of issue 6: the main job recovers the friction of a synthetic reference made by
our simulator at known parameters with other particle sets (slow: about 10 minutes)."""

import json

import pytest

from calibration.reference import SYNTHETIC_REFERENCE, load_reference
from dem_jax import cli


@pytest.mark.slow
def test_main_job_recovers_the_synthetic_friction(tmp_path):
    truth = float(load_reference(SYNTHETIC_REFERENCE).meta["true_mu"])
    start = truth + 0.3
    rc = cli.main(["calibrate", "shear-tester", "--reference", str(SYNTHETIC_REFERENCE), "--out", str(tmp_path),
                   "--start", f"mu={start}", "--no-progress"])
    assert rc == 0
    fitted = json.loads((tmp_path / "result.json").read_text())["fitted"]["mu"]
    err = abs(fitted["value"] - truth)
    assert err < 2 * fitted["sigma"], fitted  # the reported uncertainty covers the truth
    assert err < 0.1, fitted
