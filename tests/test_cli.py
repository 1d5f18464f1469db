"""The main job's command line: --quick end to end, bad arguments, interruption."""

import json
import time

import h5py
import numpy as np
import pytest

from calibration import fit as fitting
from calibration.transforms import ParameterSpace
from dem_jax import cli

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One quick job for the tests below: two iterations, and the final evaluations on a larger
    ensemble of three samples."""
    out = tmp_path_factory.mktemp("quick")
    rc = cli.main(["calibrate", "shear-tester", "--quick", "--iterations", "2", "--refine-members", "3",
                   "--out", str(out), "--no-progress"])
    return rc, out


@pytest.mark.slow
def test_quick_job_writes_every_file(quick_run, capsys):
    rc, out = quick_run
    assert rc == 0
    result = json.loads((out / "result.json").read_text())
    mu = result["fitted"]["mu"]
    assert 0 < mu["value"] < 5 and mu["sigma"] > 0
    assert result["iterations"] >= 1 and result["simulator_calls"] > result["iterations"]
    assert result["wall_time_s"] > 0
    assert len(result["model"]) == len(result["reference"]["values"]) == 4
    # the estimate is the polish of the lowest-loss iterate: each step within the secant's reach
    best_start = min(result["starts"], key=lambda r: r["best_loss"])
    assert result["polished"] and result["best_iterate"]["values"] == best_start["best"]
    path = result["polish_path"]
    assert path[0] == best_start["best"] and path[-1]["mu"] == pytest.approx(mu["value"]) and 2 <= len(path) <= 4
    space = ParameterSpace.of(["mu"])
    u = np.array([space.to_unconstrained(p) for p in path])
    assert np.all(np.abs(np.diff(u, axis=0)) <= 0.15 + 1e-6)
    assert result["sigma_if_independent"]["mu"] > 0
    with h5py.File(out / "history.h5", "r") as f:
        loss = f["start_0/loss"][()]
        assert len(loss) == result["starts"][0]["iterations"]
        assert np.isclose(loss.min(), result["starts"][0]["best_loss"])
        assert f["reference/normal_force"].attrs["units"] == "N"
    for name in ("fit.png", "convergence.png", "shear_trace.png"):
        assert (out / name).read_bytes()[:8] == PNG
    assert not list(out.glob("*.part"))


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--fit", "friction"], "unknown parameter"),
        (["--fit", "eps", "--start", "eps=0.5"], "mu must be among the fitted parameters"),
        (["--reference", "missing.csv"], "no such file"),
        (["--members", "1"], "--members must be >= 2"),
        (["--refine-members", "2"], "refine_members=2: must exceed members=2"),
        (["--start", "mu=-1"], "mu: value -1.0"),
        (["--start", "mu_wall=0.5"], "give a value for each fitted parameter"),
        (["--fit", "mu,mu_r"], "--fit mu_r needs --mu-r R"),
        (["--mu-r", "-0.1"], "the rolling friction must be >= 0"),
        (["--reference", "{tmp}/kN.csv"], "load 400000 N is outside"),
        (["--reference", "{tmp}/tiny.csv"], "below 10 sample weights"),
        (["--out", "{tmp}/file/sub"], "cannot write here"),
    ],
)
def test_bad_arguments_get_clear_errors(tmp_path, capsys, args, needle):
    """Each refused before any simulation (the quick job would take a minute)."""
    (tmp_path / "kN.csv").write_text("normal_force [kN],nu [-],nu_sigma [-]\n400,0.5,0.05\n300,0.5,0.05\n")
    (tmp_path / "tiny.csv").write_text("normal_force [N],nu [-],nu_sigma [-]\n0.4,0.5,0.05\n0.3,0.5,0.05\n")
    (tmp_path / "file").write_text("a file where a folder is needed")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    out = ["--out", str(tmp_path / "out")] if "--out" not in args else []
    t0 = time.perf_counter()
    rc = cli.main(["calibrate", "shear-tester", "--quick", *out, "--no-progress", *args])
    assert rc == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.rglob("result.json"))
    assert time.perf_counter() - t0 < 20


@pytest.mark.slow
def test_refine_members_make_the_final_evaluations(quick_run):
    """--refine-members: the loop runs the small ensemble, the secants, polish steps and
    final prediction the large one (counted run by run)."""
    rc, out = quick_run
    assert rc == 0
    result = json.loads((out / "result.json").read_text())
    assert result["members"] == 2 and result["refine_members"] == 3
    iterations = result["iterations"]
    # loop: 2 members for the start scale and per iteration, trace: 1 run;
    # refine: 3 members at the iterate, then at +-step and the new centre per polish step
    steps = len(result["polish_path"]) - 1
    assert result["simulator_calls"] == 2 * (1 + iterations) + 1 + 3 * (1 + 3 * steps)
    assert np.isfinite(result["model_sem"]).all() and result["fitted"]["mu"]["sigma"] > 0


def test_argparse_refuses_nonsense(capsys):
    with pytest.raises(SystemExit):
        cli.main(["calibrate", "shear-tester", "--iterations", "0"])
    assert "must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_interrupted_run_leaves_no_result(tmp_path, monkeypatch, capsys):
    real = fitting.fit_one

    def interrupted(*a, on_iteration=None, **kw):
        def stop(rec):
            on_iteration(rec)
            raise KeyboardInterrupt

        return real(*a, on_iteration=stop, **kw)

    monkeypatch.setattr(fitting, "fit_one", lambda model, ref, start, scale, settings, on_iteration, t0:
                        interrupted(model, ref, start, scale, settings, on_iteration=on_iteration, t0=t0))
    rc = cli.main(["calibrate", "shear-tester", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert rc == 130
    assert not (tmp_path / "result.json").exists()
    assert not list(tmp_path.glob("*.part"))
    with h5py.File(tmp_path / "history.h5", "r") as f:  # the finished iteration is on disk
        assert len(f["start_0/loss"][()]) == 1


@pytest.mark.slow
def test_a_users_own_tester_and_reference_calibrate_end_to_end(tmp_path, capsys):
    """A chamber, size range, particle count and loads unlike the shipped ones, from files."""
    assert cli.main(["show-config", "shear-tester"]) == 0
    text = capsys.readouterr().out.replace('width = "40 mm"', 'width = "25 mm"')
    text = text.replace('d_min = "0.75 mm"', 'd_min = "1 mm"').replace('d_max = "1.5 mm"', 'd_max = "1.6 mm"')
    (tmp_path / "tester.toml").write_text(text.replace("count = 280", "count = 90"))
    (tmp_path / "ref.csv").write_text("normal_force [N],nu [-],nu_sigma [-]\n250,0.32,0.04\n150,0.34,0.04\n80,0.36,0.04\n")
    out = tmp_path / "out"
    rc = cli.main(["calibrate", "shear-tester", "--quick", "--config", str(tmp_path / "tester.toml"), "--reference",
                   str(tmp_path / "ref.csv"), "--iterations", "2", "--no-polish", "--out", str(out), "--no-progress"])
    assert rc == 0
    result = json.loads((out / "result.json").read_text())
    tester = result["tester"]
    assert (tester["width"], tester["d_min"], tester["d_max"], tester["n_particles"]) == (0.025, 0.001, 0.0016, 90)
    assert tester["loads"] == [250.0, 150.0, 80.0] and len(result["model"]) == 3
    assert 0 < result["fitted"]["mu"]["value"] < 5 and result["fitted"]["mu"]["sigma"] > 0
