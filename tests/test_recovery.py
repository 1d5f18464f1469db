"""Must-show of issue 6: the main job recovers the friction of a synthetic reference made by
our simulator at known parameters with other particle sets (slow: about 15 minutes).

The final steps run on 24 samples (--refine-members): with the loop's 6 alone the estimate
scatters by sigma_1 / sqrt(6) ~ 0.09 in mu and its sigma, estimated from 6 samples, is itself
too uncertain for a 2-sigma check (measured: 0.851 +- 0.053 against the truth 0.7)."""

import json

import pytest

from calibration.reference import SYNTHETIC_REFERENCE, load_reference
from dem_jax import cli


@pytest.mark.slow
def test_main_job_recovers_the_synthetic_friction(tmp_path):
    truth = float(load_reference(SYNTHETIC_REFERENCE).meta["true_mu"])
    start = truth + 0.3
    rc = cli.main(["calibrate", "shear-tester", "--reference", str(SYNTHETIC_REFERENCE), "--out", str(tmp_path),
                   "--start", f"mu={start}", "--refine-members", "24", "--no-progress"])
    assert rc == 0
    fitted = json.loads((tmp_path / "result.json").read_text())["fitted"]["mu"]
    err = abs(fitted["value"] - truth)
    assert err < 2 * fitted["sigma"], fitted  # the reported uncertainty covers the truth
    assert err < 0.1, fitted
