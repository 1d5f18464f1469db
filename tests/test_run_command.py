"""`dem-jax run NAME --quick` for every scenario of the catalog: the outcome file, the figures and
a trajectory, outcomes that obey the scenario's own balance (mass, particle count, P = T omega);
and a run killed mid-way resumes to the result of the run never stopped."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dem_jax import cli
from dem_jax.io.trajectory import read_trajectory
from dem_jax.scenarios.catalog import SCENARIOS

pytestmark = pytest.mark.slow


def _command(name, out, *extra):
    return ["run", name, "--quick", "--frames", "4", "--out", str(out), "--no-progress", *extra]


def _outcome(out):
    (member,) = json.loads((out / "outcomes.json").read_text())["members"]
    return member


def _run(name, out, subprocess_run: bool = False):
    """dem-jax run NAME --quick in this process (float64, the suite's) or as the command (float32)."""
    if subprocess_run:
        subprocess.run([sys.executable, "-m", "dem_jax.cli", *_command(name, out)], check=True, capture_output=True)
    else:
        assert cli.main(_command(name, out)) == 0
    member = _outcome(out)
    for figure in {"ball-mill": ["power.png"], "tumbler": ["mixing.png"], "hopper": ["lines.png"],
                   "shear-tester": ["shear_trace.png"], "cutter": ["counts.png"], "shaken-box": ["segregation.png"],
                   "conveyor": ["segregation.png"], "centrifugal-mill": ["profile.png"],
                   "dragline": ["fill.png"]}[name] + ["snapshot.png"]:
        assert (out / figure).stat().st_size > 10_000
    traj = read_trajectory(out / "member_0" / "trajectory.h5")
    assert len(traj["step"]) >= 5 and np.all(np.diff(traj["step"]) > 0)
    return member


def test_ball_mill_power_is_torque_times_speed(tmp_path):
    m = _run("ball-mill", tmp_path / "mill")
    spec = SCENARIOS["ball-mill"].quick()
    omega = spec.mill.omega(spec.speed)
    assert m["power"] > 0 and m["power"] == pytest.approx(abs(m["torque"] * omega), rel=0.01)
    assert m["fill"] == pytest.approx(spec.mill.fill, rel=0.3)


def test_tumbler_mixes(tmp_path):
    out = tmp_path / "tumbler"
    m = _run("tumbler", out)
    assert 0.3 < m["mixing"] < 0.9  # from segregated (about 1) towards mixed in half a revolution
    assert m["n_discs"] > 300


def test_hopper_mass_balance(tmp_path):
    m = _run("hopper", tmp_path / "hopper")
    np.testing.assert_allclose(m["crossed"], m["lost_above"], rtol=1e-4)
    assert m["discharged"] == pytest.approx(m["crossed"][0], rel=1e-4) and m["steady_rate"] > 0
    assert 0.5 < m["wall_share"] < 1.0  # the walls carry most of the bed's weight


def test_shear_tester_friction(tmp_path):
    m = _run("shear-tester", tmp_path / "tester")
    assert m["loads"] == [400.0, 300.0, 200.0, 100.0]
    assert all(0.1 < nu < 0.8 for nu in m["nu"])


def test_shear_tester_in_3d(tmp_path):
    """`run shear-tester --dim 3 --quick`: the cell of spheres at its [run] friction; nu per load
    below mu (the plate's Coulomb bound) and a 3-D trajectory."""
    out = tmp_path / "cell"
    assert cli.main(_command("shear-tester", out, "--dim", "3")) == 0
    m = _outcome(out)
    assert m["loads"] == [4.0, 3.0, 2.0, 1.0] and m["n_particles"] == 150
    assert all(0.05 < nu < 0.4 * 1.1 for nu in m["nu"])
    assert (out / "shear_trace.png").stat().st_size > 10_000
    traj = read_trajectory(out / "member_0" / "trajectory.h5")
    assert traj["position"].shape[-1] == 3 and len(traj["step"]) >= 5


def test_ball_mill_in_3d(tmp_path):
    """`run ball-mill --dim 3 --quick`: the periodic slice of spheres; power per metre = torque
    per metre x speed, the charge the size asked for, a 3-D trajectory."""
    from dem_jax.scenarios.catalog import SCENARIOS_3D

    out = tmp_path / "mill3d"
    assert cli.main(_command("ball-mill", out, "--dim", "3")) == 0
    m = _outcome(out)
    spec = SCENARIOS_3D["ball-mill"].quick()
    assert m["power"] > 0 and m["power"] == pytest.approx(abs(m["torque"] * spec.mill.omega(spec.speed)), rel=0.01)
    assert m["n_balls"] == spec.mill.n_balls and m["fill"] == pytest.approx(spec.mill.fill, rel=0.3)
    assert (out / "power.png").stat().st_size > 10_000 and (out / "snapshot.png").stat().st_size > 10_000
    traj = read_trajectory(out / "member_0" / "trajectory.h5")
    assert traj["position"].shape[-1] == 3 and len(traj["step"]) >= 5


def test_hopper_in_3d(tmp_path):
    """`run hopper --dim 3 --quick`: the slice of the slot hopper drains; the rate over the run
    (discharged / the time after the first beads left) is near the steady rate."""
    from dem_jax.scenarios.catalog import SCENARIOS_3D

    out = tmp_path / "hopper3d"
    assert cli.main(_command("hopper", out, "--dim", "3")) == 0
    m = _outcome(out)
    spec = SCENARIOS_3D["hopper"].quick()
    assert m["n_spheres"] == spec.n_spheres and 1000 < m["bulk_density"] < 0.7 * spec.density
    assert m["steady_rate"] > 0 and 0 < m["discharged"] < m["steady_rate"] * spec.duration
    assert (out / "discharge.png").stat().st_size > 10_000 and (out / "snapshot.png").stat().st_size > 10_000
    traj = read_trajectory(out / "member_0" / "trajectory.h5")
    assert traj["position"].shape[-1] == 3 and len(traj["step"]) >= 5


def test_shaken_box_starts_with_the_large_discs_below(tmp_path):
    m = _run("shaken-box", tmp_path / "box")
    assert m["separation_start"] < -0.3  # the hexagonal bed of large discs under the small ones
    assert np.isfinite(m["separation_rate"]) and 0 < m["index_end"] <= 1.0


def test_conveyor_heights_oscillate_with_the_idler_period(tmp_path):
    m = _run("conveyor", tmp_path / "belt")
    c = SCENARIOS["conveyor"].quick()
    assert m["period"] == pytest.approx(c.idler_spacing / c.belt_speed, rel=0.05)
    assert m["speed"] == pytest.approx(c.belt_speed, rel=0.02)
    assert c.duration * c.belt_speed <= m["distance"] < (c.duration + 2 * c.record_interval) * c.belt_speed


def test_centrifugal_mill_draws_power(tmp_path):
    m = _run("centrifugal-mill", tmp_path / "cmill")
    assert m["power"] > 0 and 0 <= m["steadiness"] < 1


def test_dragline_bucket_fills(tmp_path):
    m = _run("dragline", tmp_path / "dragline")
    assert m["drag_coefficient"] > 0 and m["final_mass"] > 0 and m["peak_drag"] > 0


@pytest.fixture(scope="module")
def cutter_whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("cutter") / "whole"
    return out, _run("cutter", out, subprocess_run=True)  # as the killed run below runs


def test_cutter_counts_every_particle(cutter_whole):
    _, m = cutter_whole
    left = m["n_particles"] - m["sampled"] - m["unresolved"]
    assert m["sampled"] > 0 and left > 0 and m["unresolved"] >= 0
    assert 50 < m["score"] < 200


def test_a_killed_run_resumes_to_the_uninterrupted_result(cutter_whole, tmp_path):
    whole, _ = cutter_whole
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "dem_jax.cli", *_command("cutter", out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    records = out / "member_0" / "records"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None and len(list(records.glob("*.npz"))) < 2:
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "outcomes.json").exists()
    subprocess.run(cmd + ["--resume"], check=True, capture_output=True)
    assert json.loads((out / "outcomes.json").read_text()) == json.loads((whole / "outcomes.json").read_text())
    a, b = read_trajectory(whole / "member_0" / "trajectory.h5"), read_trajectory(out / "member_0" / "trajectory.h5")
    np.testing.assert_array_equal(a["step"], b["step"])
    np.testing.assert_array_equal(a["position"], b["position"])
    assert math.isfinite(json.loads((out / "outcomes.json").read_text())["mean"]["score"])
