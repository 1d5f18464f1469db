"""Reference data files: the shipped ones load; bad ones fail with errors that name the fix."""

import numpy as np
import pytest

from calibration.reference import (
    SEED_REFERENCE,
    SYNTHETIC_REFERENCE,
    SYNTHETIC_REFERENCE_MU09,
    ReferenceData,
    ReferenceError,
    load_reference,
    save_reference,
)

GOOD = "normal_force [N],nu [-],nu_sigma [-]\n400,0.5,0.02\n300,0.6,0.02\n"


def write(tmp_path, text, name="ref.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_references_load():
    seed = load_reference(SEED_REFERENCE)
    assert seed.conditions == (400.0, 300.0, 200.0, 100.0)
    np.testing.assert_allclose(seed.values, [0.51, 0.54, 0.73, 0.78])
    for path, mu in ((SYNTHETIC_REFERENCE, 0.7), (SYNTHETIC_REFERENCE_MU09, 0.9)):
        synth = load_reference(path)
        assert float(synth.meta["true_mu"]) == mu and synth.conditions == seed.conditions
        assert np.all(synth.sigma > 0)


def test_units_are_converted_and_metadata_read(tmp_path):
    ref = load_reference(write(tmp_path, "# source: lab 3\nnu [-],normal_force [kN],nu_sigma [1]\n0.5,0.4,0.01\n0.6,0.2,0.01\n"))
    assert ref.conditions == (400.0, 200.0)
    assert ref.meta["source"] == "lab 3"


@pytest.mark.parametrize(
    "text, needle",
    [
        ("normal_force [N],nu [-]\n400,0.5\n", "missing column(s) ['nu_sigma']"),
        ("normal_force [lbf],nu [-],nu_sigma [-]\n400,0.5,0.1\n", "allowed: ['N', 'kN']"),
        ("normal_force,nu [-],nu_sigma [-]\n400,0.5,0.1\n", "has no unit"),
        ("normal_force [N],nu [-],nu_sigma [-]\n400,nan,0.1\n", "nu is NaN or infinite in data row(s) [1]"),
        ("normal_force [N],nu [-],nu_sigma [-]\n300,0.5,0.1\n400,0.5,0.1\n", "strictly decreasing"),
        ("normal_force [N],nu [-],nu_sigma [-]\n400,0.5,0.1\n400,0.5,0.1\n", "strictly decreasing"),
        ("normal_force [N],nu [-],nu_sigma [-]\n400,0.5,0\n", "nu_sigma must be > 0"),
        ("normal_force [N],nu [-],nu_sigma [-]\n400,abc,0.1\n", "not a number"),
        ("normal_force [N],nu [-],nu_sigma [-]\n", "no data rows"),
        ("# only comments\n", "no header line"),
        ("normal_force [N],nu [-],nu_sigma [-]\n-5,0.5,0.1\n", "must be > 0"),
        ("normal_force [N],nu [-],nu_sigma [-]\n" + "".join(f"{1000 - k},0.5,0.1\n" for k in range(21)),
         "21 data rows; a shear test has at most 20 load states"),
    ],
)
def test_bad_files_are_refused_with_the_reason(tmp_path, text, needle):
    with pytest.raises(ReferenceError) as e:
        load_reference(write(tmp_path, text))
    assert needle in str(e.value)
    assert "ref.csv" in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(ReferenceError, match="no such file"):
        load_reference(tmp_path / "nope.csv")


def test_csv_round_trip(tmp_path):
    ref = load_reference(write(tmp_path, GOOD))
    ref2 = ReferenceData(ref.conditions, ref.values, ref.sigma, {"true_mu": "0.7"})
    save_reference(tmp_path / "out.csv", ref2)
    back = load_reference(tmp_path / "out.csv")
    assert back.conditions == ref.conditions and back.meta == {"true_mu": "0.7"}
    np.testing.assert_allclose(back.values, ref.values)
    np.testing.assert_allclose(back.sigma, ref.sigma)


def test_hdf5_reference(tmp_path):
    import h5py

    p = tmp_path / "ref.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("normal_force", data=[0.4, 0.3]).attrs["units"] = "kN"
        f.create_dataset("nu", data=[0.5, 0.6]).attrs["units"] = "-"
        f.create_dataset("nu_sigma", data=[0.01, 0.01]).attrs["units"] = "-"
        f.attrs["source"] = "test"
    ref = load_reference(p)
    assert ref.conditions == (400.0, 300.0) and ref.meta["source"] == "test"
    with h5py.File(p, "a") as f:
        f["nu"].attrs["units"] = "%"
    with pytest.raises(ReferenceError, match="dataset 'nu' has units '%'"):
        load_reference(p)


def test_text_that_is_not_utf8_and_a_binary_h5_are_refused_naming_the_file(tmp_path):
    bad = tmp_path / "latin1.csv"
    bad.write_bytes("# operator: Jos\xe9\nnormal_force [N],nu [-],nu_sigma [-]\n400,0.5,0.1\n".encode("latin-1"))
    with pytest.raises(ReferenceError, match="latin1.csv: not UTF-8 text"):
        load_reference(bad)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(ReferenceError, match="junk.h5: not an HDF5 file"):
        load_reference(junk)
