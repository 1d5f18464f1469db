"""Scenario settings files: the shear tester's TOML with units reads back exactly, and every
kind of bad file is refused naming the file and the key."""

import dataclasses

import pytest

from dem_jax import cli
from dem_jax.scenarios import shear_tester as st
from dem_jax.scenarios.files import SettingsError


def test_the_printed_defaults_read_back_and_a_users_file_changes_what_it_names(tmp_path, capsys):
    assert cli.main(["show-config", "shear-tester"]) == 0
    path = tmp_path / "tester.toml"
    path.write_text(capsys.readouterr().out)
    assert st.read_tester(path) == st.ShearTester()
    text = path.read_text().replace('width = "40 mm"', 'width = "2.5 cm"').replace("count = 280", "count = 150")
    text = text.replace('kn = "1e+06 N/m"', 'kn = "0.8 MN/m"').replace("# mu_r = ...", "mu_r = 0.1")
    path.write_text(text)
    t = st.read_tester(path)
    assert (t.width, t.n_particles, t.kn, t.mu_r) == (pytest.approx(0.025), 150, pytest.approx(8e5), 0.1)
    assert dataclasses.replace(t, width=0.04, n_particles=280, kn=1e6, mu_r=None) == st.ShearTester()
    short = tmp_path / "short.toml"  # keys left out keep the base's values
    short.write_text('[particles]\nd_max = "1.2 mm"\n')
    base = st.ShearTester(n_particles=120)
    got = st.read_tester(short, base)
    assert got.d_max == pytest.approx(1.2e-3) and dataclasses.replace(got, d_max=base.d_max) == base


@pytest.mark.parametrize("text, needle", [
    ('[chamber]\nwidth = 0.04\n', "chamber.width = 0.04 has no unit"),
    ('[chamber]\nwidth = "40 N"\n', "the unit of a length is one of"),
    ('[chamber]\nwidth = "forty mm"\n', "write a number and a unit"),
    ('[chamber]\nwidht = "40 mm"\n', "unknown key chamber.widht; [chamber] has"),
    ('[machine]\nwidth = "40 mm"\n', "unknown section [machine]"),
    ('[particles]\ncount = 150.5\n', "particles.count = 150.5: must be a whole number"),
    ('[contact]\neps = "0.5 -"\n', "contact.eps = '0.5 -': must be a plain number"),
    ('[chamber]\nwidth = "-40 mm"\n', "chamber.width (width)"),
    ('[particles]\naspect = 0.05\n', "aspect"),
    ('[chamber]\nwidth = "40 mm"\nwidth = "30 mm"\n', "not valid TOML"),
])
def test_bad_settings_files_are_refused_naming_the_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SettingsError) as e:
        st.read_tester(path)
    assert needle in str(e.value) and "bad.toml" in str(e.value)


def test_the_calibration_refuses_a_bad_tester_file_before_any_simulation(tmp_path, capsys):
    path = tmp_path / "tester.toml"
    path.write_text('[particles]\nd_min = "2 mm"\nd_max = "1 mm"\n')
    rc = cli.main(["calibrate", "shear-tester", "--quick", "--config", str(path), "--out", str(tmp_path / "out"),
                   "--no-progress"])
    assert rc == 2 and "tester.toml" in capsys.readouterr().err and not (tmp_path / "out").exists()


NAMES = ["ball-mill", "tumbler", "hopper", "shear-tester", "cutter", "shaken-box", "conveyor", "centrifugal-mill",
         "dragline"]


def test_the_command_line_knows_every_scenario_of_the_catalog():
    from dem_jax.scenarios.catalog import SCENARIOS

    assert sorted(SCENARIOS) == sorted(NAMES)
    with pytest.raises(SystemExit):
        cli.parser().parse_args(["run", "mixer"])
    for name in NAMES:
        assert cli.parser().parse_args(["run", name]).scenario == name


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("quick", [False, True])
def test_every_scenarios_printed_settings_read_back(tmp_path, capsys, name, quick):
    from dem_jax.scenarios.catalog import SCENARIOS
    from dem_jax.scenarios.files import read_settings

    spec = SCENARIOS[name]
    assert cli.main(["show-config", name] + (["--quick"] if quick else [])) == 0
    path = tmp_path / f"{name}.toml"
    path.write_text(capsys.readouterr().out)
    assert read_settings(path, spec.settings, spec.schema) == (spec.quick() if quick else spec.settings())


@pytest.mark.parametrize("quick", [False, True])
def test_the_3d_hoppers_printed_settings_read_back(tmp_path, capsys, quick):
    from dem_jax.scenarios.catalog import SCENARIOS_3D
    from dem_jax.scenarios.files import read_settings

    spec = SCENARIOS_3D["hopper"]
    assert cli.main(["show-config", "hopper", "--dim", "3"] + (["--quick"] if quick else [])) == 0
    path = tmp_path / "hopper.toml"
    path.write_text(capsys.readouterr().out)
    assert read_settings(path, spec.settings, spec.schema) == (spec.quick() if quick else spec.settings())
    text = path.read_text()
    path.write_text(text.replace('outlet = "0.03 m"', 'outlet = "8 mm"').replace('outlet = "0.02 m"', 'outlet = "8 mm"'))
    with pytest.raises(ValueError, match="outlet=0.008 m jams at once"):
        read_settings(path, spec.settings, spec.schema)


@pytest.mark.parametrize("quick", [False, True])
def test_the_3d_mills_printed_settings_read_back(tmp_path, capsys, quick):
    from dem_jax.scenarios.catalog import SCENARIOS_3D
    from dem_jax.scenarios.files import read_settings

    spec = SCENARIOS_3D["ball-mill"]
    assert cli.main(["show-config", "ball-mill", "--dim", "3"] + (["--quick"] if quick else [])) == 0
    path = tmp_path / "mill.toml"
    path.write_text(capsys.readouterr().out)
    assert read_settings(path, spec.settings, spec.schema) == (spec.quick() if quick else spec.settings())
    path.write_text(path.read_text().replace('length = "0.08 m"', 'length = "3 cm"'))
    if not quick:
        with pytest.raises(ValueError, match="below 3 cells of the periodic slice"):
            read_settings(path, spec.settings, spec.schema)


@pytest.mark.parametrize("quick", [False, True])
def test_the_3d_cells_printed_settings_read_back_for_run_and_calibrate(tmp_path, capsys, quick):
    """`show-config shear-tester --dim 3` prints one file that `run --dim 3` and `calibrate
    --dim 3` both read: the run's settings (with mu_r) and the cell with its loads."""
    import dataclasses

    from dem_jax.scenarios.catalog import SCENARIOS_3D
    from dem_jax.scenarios.files import read_settings
    from dem_jax.scenarios.shear_cell_3d import read_cell

    spec = SCENARIOS_3D["shear-tester"]
    assert cli.main(["show-config", "shear-tester", "--dim", "3"] + (["--quick"] if quick else [])) == 0
    path = tmp_path / "cell.toml"
    path.write_text(capsys.readouterr().out)
    expected = spec.quick() if quick else spec.settings()
    assert read_settings(path, spec.settings, spec.schema) == expected
    assert read_cell(path) == expected.tester
    path.write_text(path.read_text().replace("# mu_r = ...", "mu_r = 0.1"))
    assert read_cell(path) == dataclasses.replace(expected.tester, mu_r=0.1)


@pytest.mark.parametrize("name, text, needle", [
    ("shear-tester", '[run]\nloads = "400 N"\n', "run.loads = '400 N': must be a list of values"),
    ("shear-tester", '[run]\nloads = ["400 kN"]\n', "load 400000 N is outside"),
    ("ball-mill", '[charge]\nsizes = [["4 cm"]]\n', "must be a list of [size, fraction] pairs"),
    ("ball-mill", '[charge]\nsizes = [[0.04, 0.5]]\n', "charge.sizes = 0.04 has no unit"),
    ("ball-mill", '[run]\nspeed = 4.0\n', "run.speed (speed)"),
    ("cutter", '[cutter]\ndesign = 3\n', "cutter.design = 3: must be a string in quotes"),
    ("hopper", '[run]\nsample_heights = ["5 m"]\n', "sample_heights"),
    ("shaken-box", '[box]\nkind = "shape"\n', "ShakenBox.kind must be one of"),
    ("shaken-box", '[box]\nheight = "0.3 m"\n[shaking]\namplitude = "5 cm"\nfrequency = 8.0\n', "throws discs"),
    ("conveyor", '[belt]\nsag = "1 m"\n', "no tensioned belt hangs so deep"),
])
def test_bad_scenario_files_are_refused_before_any_simulation(tmp_path, capsys, name, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["run", name, "--quick", "--config", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "bad.toml" in err and not out.exists()
