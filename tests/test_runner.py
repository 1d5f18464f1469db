"""Resumable scenario runs (dem_jax.scenarios.runner): a run paused, or killed between the files of a
segment, and resumed equals the run never stopped, bit for bit; the folder is checked before
any simulation."""

import dataclasses
import json
import shutil

import jax
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.io.checkpoint import load_checkpoint
from dem_jax.io.trajectory import TrajectoryWriter, read_trajectory
from dem_jax.scenarios.files import Key
from dem_jax.scenarios.runner import Plan, RunFolderError, read_member, run_scenario
from dem_jax.simulate import start_state


@dataclasses.dataclass(frozen=True)
class Tiny:
    steps: int = 1600
    mu: float = 0.5
    linger: int = 0  # steps run on after the plan, in extensions of 400


TINY_FILE = (Key("run", "steps", "steps", "count"), Key("run", "mu", "mu", "number"),
             Key("run", "linger", "linger", "count"))


def observe(state, params):
    return {"lid_y": state.bodies.ref[0, 1], "ke": dj.measure.kinetic_energy(state)}


class TinyScenario:
    """Discs with friction in a box under a force-controlled lid that also slides sideways."""

    name, settings, schema, summary = "tiny", Tiny, TINY_FILE, "a test bed"

    def quick(self):
        return Tiny()

    def prepare(self, s, key, progress):
        parts = dj.generate.lattice_discs(key, 40, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3, gap=0.02)
        lid = dj.make_walls([[0.0, 0.012]], [[0.01, 0.012]], body=0)
        walls = dj.join_walls(dj.box_walls((0.0, 0.0), (0.01, 0.02), open_top=True), lid)
        bodies = dj.make_bodies([[0.005, 0.012]], axis=[[0.0, -1.0]], mass=[0.01], load_values=[[0.5]],
                                servo_c=[1.0], vel=[[0.01, 0.0]])
        params = dj.make_params(kn=1e4, mu=s.mu, eps=0.4)
        # every member gets the same config, so they share one compiled program
        cfg = dj.make_config(parts, 2e-5, (-1e-3, -1e-3), (0.011, 0.021), skin=3e-4, walls=walls, max_neighbors=8,
                             max_wall_contacts=128).replace(cell_size=1.5e-3)
        state, cfg = start_state(parts, params, cfg, walls, bodies)
        return state, params, cfg

    def plan(self, s, state, config):
        return Plan(s.steps, observe, 10)

    def extend(self, s, records, steps_done):
        assert len(records["ke"]) == steps_done // 10  # the records up to the decision, no more
        return 400 if steps_done < s.steps + s.linger else 0

    def outcomes(self, s, start, final, records, config):
        return {"lid_y": float(records["lid_y"][-1]), "ke": records["ke"][::40].tolist(), "steps": int(final.step)}

    def figures(self, s, members, folder):
        return []


SPEC = TinyScenario()


def _leaves_equal(a, b):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _same_run(a, b):
    """Two run folders hold the same result: outcomes, final checkpoints, trajectories."""
    assert json.loads((a / "outcomes.json").read_text()) == json.loads((b / "outcomes.json").read_text())
    for member in sorted(p.name for p in a.glob("member_*")):
        _leaves_equal(load_checkpoint(a / member / "checkpoint.h5")[0], load_checkpoint(b / member / "checkpoint.h5")[0])
        ta, tb = read_trajectory(a / member / "trajectory.h5"), read_trajectory(b / member / "trajectory.h5")
        np.testing.assert_array_equal(ta["step"], tb["step"])
        np.testing.assert_array_equal(ta["position"], tb["position"])
        np.testing.assert_array_equal(ta["bodies/ref"], tb["bodies/ref"])


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The uninterrupted run: 2 members, 4 segments each, and two extensions of 400 steps."""
    out = tmp_path_factory.mktemp("whole")
    res = run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4)
    assert res.finished
    return out


def test_paused_run_resumes_to_the_same_result(whole, tmp_path):
    out = tmp_path / "paused"
    first = run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4, max_segments=5)
    assert not first.finished and not (out / "outcomes.json").exists()
    # member 0 finished its 4 segments and its first extension; member 1 has not started
    assert (out / "member_0" / "outcomes.json").exists() is False
    run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4, resume=True, max_segments=3)
    last = run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4, resume=True)
    assert last.finished
    _same_run(whole, out)
    steps = json.loads((out / "outcomes.json").read_text())["members"][0]["steps"]
    assert steps == 1600 + 800  # the plan and both extensions
    summary = json.loads((out / "outcomes.json").read_text())
    ke = np.array([m["ke"] for m in summary["members"]])
    np.testing.assert_allclose(summary["mean"]["ke"], ke.mean(axis=0))
    np.testing.assert_allclose(summary["stderr"]["ke"], ke.std(axis=0, ddof=1) / np.sqrt(2))


def test_a_member_folder_reads_back_its_records_while_the_run_is_paused(whole, tmp_path):
    out = tmp_path / "paused"
    run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4, max_segments=2)
    part, full = read_member(out / "member_0"), read_member(whole / "member_0")
    np.testing.assert_array_equal(full["ke"][::40], json.loads((whole / "outcomes.json").read_text())["members"][0]["ke"])
    n = len(part["ke"])
    assert 0 < n < len(full["ke"])
    np.testing.assert_array_equal(part["ke"], full["ke"][:n])
    dt = load_checkpoint(whole / "member_0" / "prepared.h5")[1].dt
    np.testing.assert_allclose(full["time"], (np.arange(len(full["ke"])) + 1) * 10 * dt, rtol=1e-12)
    with pytest.raises(RunFolderError, match="member folder"):
        read_member(whole)


def test_killed_between_a_segments_files_resumes_to_the_same_result(whole, tmp_path):
    """A kill after a segment's records were written but before its checkpoint, and one after
    the checkpoint but before its trajectory frame: nothing is lost or doubled."""
    out = tmp_path / "killed"
    run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4, max_segments=2)
    records = out / "member_0" / "records"
    ahead = tmp_path / "ahead"
    run_scenario(SPEC, Tiny(linger=800), ahead, members=2, frames=4, max_segments=3)
    (extra,) = set(p.name for p in (ahead / "member_0" / "records").iterdir()) - set(p.name for p in records.iterdir())
    shutil.copy(ahead / "member_0" / "records" / extra, records / extra)  # the records of a segment not checkpointed
    step = int(load_checkpoint(out / "member_0" / "checkpoint.h5")[0].step)
    TrajectoryWriter.reopen(out / "member_0" / "trajectory.h5", step - 1).close()  # its last frame not written
    assert read_trajectory(out / "member_0" / "trajectory.h5")["step"][-1] < step
    run_scenario(SPEC, Tiny(linger=800), out, members=2, frames=4, resume=True)
    _same_run(whole, out)


def test_the_folder_is_checked_before_any_simulation(whole, tmp_path):
    with pytest.raises(RunFolderError, match="holds a run already; continue it with --resume"):
        run_scenario(SPEC, Tiny(linger=800), whole, members=2, frames=4)
    with pytest.raises(RunFolderError, match="started with other settings"):
        run_scenario(SPEC, Tiny(linger=400), whole, members=2, frames=4, resume=True)
    with pytest.raises(RunFolderError, match="started with members=2, not members=3"):
        run_scenario(SPEC, Tiny(linger=800), whole, members=3, frames=4, resume=True)
    with pytest.raises(RunFolderError, match="no run to resume here"):
        run_scenario(SPEC, Tiny(), tmp_path / "empty", resume=True)
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    with pytest.raises(OSError, match="file"):
        run_scenario(SPEC, Tiny(), blocked / "run")
    # a finished run resumed again is read back, not rerun
    again = run_scenario(SPEC, Tiny(linger=800), whole, members=2, frames=4, resume=True)
    assert again.finished and again.summary == json.loads((whole / "outcomes.json").read_text())
