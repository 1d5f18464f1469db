"""H5MD trajectories (issue 5, must-shows 1 and 3): a run's frames open in an independent
reader (pyh5md) and round-trip through ours; a writer killed between frames leaves a readable
file with every frame it completed."""

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pyh5md
import pytest

import dem_jax as dj
from dem_jax.io.trajectory import TrajectoryWriter, read_trajectory, recover

sys.path.insert(0, os.path.dirname(__file__))
from test_checkpoint import scene  # noqa: E402


def test_trajectory_opens_in_pyh5md_and_round_trips(tmp_path):
    parts, walls, bodies, params, cfg = scene()
    path = tmp_path / "traj.h5"
    every, n = 500, 3000
    frames = []
    with TrajectoryWriter(path, parts, cfg, walls=walls, bodies=bodies) as w:
        def keep(state):
            w.append(state)
            frames.append(state)
        res = dj.run(parts, params, cfg, n, walls=walls, bodies=bodies, callback=keep, chunk_steps=every)
    assert len(frames) == n // every + 1
    # an independent reader: pyh5md checks the h5md header and reads the time-dependent elements
    with pyh5md.File(str(path), "r") as f:
        pos = pyh5md.element(f["particles/all"], "position")
        assert pos.element_type == "TimeElement"
        assert pos.value.shape == (len(frames), parts.n, 2)
        np.testing.assert_array_equal(pos.step[()], every * np.arange(len(frames)))
        np.testing.assert_allclose(pos.time[()], cfg.dt * every * np.arange(len(frames)))
        np.testing.assert_array_equal(pos.value[-1], np.asarray(res.state.particles.pos))
        assert f["h5md"].attrs["version"].tolist() == [1, 1] and f["particles/all/box"].attrs["dimension"] == 2
    # ours: every field of every frame
    tr = read_trajectory(path)
    for k, s in enumerate(frames):
        np.testing.assert_array_equal(tr["position"][k], np.asarray(s.particles.pos))
        np.testing.assert_array_equal(tr["velocity"][k], np.asarray(s.particles.vel))
        np.testing.assert_array_equal(tr["force"][k], np.asarray(s.force))
        np.testing.assert_array_equal(tr["bodies/force"][k], np.asarray(s.bodies.force))
        np.testing.assert_array_equal(tr["bodies/ref"][k], np.asarray(s.bodies.ref))
        np.testing.assert_array_equal(tr["walls/a"][k], np.asarray(s.walls.a))
    for name in ("radius", "mass", "active"):
        np.testing.assert_array_equal(tr[name], np.asarray(getattr(parts, name)))
    np.testing.assert_array_equal(tr["species"], np.asarray(parts.material))
    assert tr["config"]["dt"] == cfg.dt
    with pytest.raises(ValueError, match="unknown fields"):
        TrajectoryWriter(tmp_path / "x.h5", parts, cfg, fields=("position", "spin"))
    # HDF5 1.10's own tools (Debian 12's h5dump) read the file format we write
    if shutil.which("h5dump"):
        dump = subprocess.run(["h5dump", "-d", "/particles/all/position/value", str(path)], capture_output=True, text=True)
        assert dump.returncode == 0, dump.stderr
        assert f"DATASPACE  SIMPLE {{ ( {len(frames)}, {parts.n}, 2 )" in dump.stdout


WRITER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {tests!r})
    import jax
    jax.config.update("jax_enable_x64", True)
    import dem_jax as dj
    from dem_jax.io.trajectory import TrajectoryWriter
    from test_checkpoint import scene
    parts, walls, bodies, params, cfg = scene()
    w = TrajectoryWriter({path!r}, parts, cfg, walls=walls, bodies=bodies)
    def slow(state):
        w.append(state)
        print("frame", w.frames, flush=True)
        time.sleep(0.5)
    dj.run(parts, params, cfg, 100_000, walls=walls, bodies=bodies, callback=slow, chunk_steps=100)
""")


@pytest.mark.slow
def test_killed_writer_leaves_all_completed_frames(tmp_path):
    path = tmp_path / "killed.h5"
    code = WRITER.format(tests=os.path.dirname(__file__), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    seen = 0
    for line in proc.stdout:
        seen = int(line.split()[1])
        if seen == 4:
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait(timeout=60)
    assert seen == 4
    tr = read_trajectory(path)
    assert tr["position"].shape[0] >= 4  # (a fifth may have been completed before the kill landed)
    np.testing.assert_array_equal(tr["step"][:4], 100 * np.arange(4))
    assert np.all(np.isfinite(tr["position"]))
    # a killed SWMR writer leaves the file marked open; recover() rewrites it clean for any tool
    assert recover(path) == tr["position"].shape[0]
    with pyh5md.File(str(path), "r") as f:
        assert pyh5md.element(f["particles/all"], "position").value.shape[0] == tr["position"].shape[0]


FAST_WRITER = (WRITER.replace("time.sleep(0.5)", "pass").replace("chunk_steps=100", "chunk_steps=10")
               .replace("    w.append(state)\n", "    print('begin', w.frames, flush=True)\n    w.append(state)\n"))


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.0029])
def test_writer_killed_during_a_write_leaves_every_completed_frame(tmp_path, delay):
    """The writer does little but write (a frame every 10 steps), and is killed as it
    starts writing frame 20 (delay 0) or a few milliseconds into it."""
    path = tmp_path / "killed.h5"
    proc = subprocess.Popen([sys.executable, "-c", FAST_WRITER.format(tests=os.path.dirname(__file__), path=str(path))],
                            stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.split() == ["begin", "20"]:  # frames 0..19 are complete, frame 20 is being written
            time.sleep(delay)
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait(timeout=60)
    tr = read_trajectory(path)
    frames = tr["position"].shape[0]
    assert frames >= 20
    np.testing.assert_array_equal(tr["step"], 10 * np.arange(frames))
    for name in ("position", "velocity", "force", "bodies/ref", "walls/a"):
        assert tr[name].shape[0] == frames and np.all(np.isfinite(tr[name]))


def test_plot_command_draws_a_frame_and_refuses_bad_requests(tmp_path, capsys):
    from dem_jax import cli

    parts, walls, bodies, params, cfg = scene()
    path = tmp_path / "traj.h5"
    with TrajectoryWriter(path, parts, cfg, walls=walls, bodies=bodies, fields=("position",)) as w:
        dj.run(parts, params, cfg, 1000, walls=walls, bodies=bodies, callback=w.append, chunk_steps=500)
    out = tmp_path / "snap.png"
    assert cli.main(["plot", str(path), "--frame", "1", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    assert cli.main(["plot", str(path), "--frame", "7"]) == 2
    assert cli.main(["plot", str(path), "--color", "speed"]) == 2  # no velocities stored
    assert "lacks" in capsys.readouterr().err
    assert cli.main(["plot", str(tmp_path / "missing.h5")]) == 2


def test_animation_has_every_frame_and_falls_back_to_gif_without_ffmpeg(tmp_path, monkeypatch):
    from matplotlib import animation
    from PIL import Image

    from dem_jax import cli, plot

    parts, walls, bodies, params, cfg = scene()
    path = tmp_path / "traj.h5"
    with TrajectoryWriter(path, parts, cfg, walls=walls, bodies=bodies) as w:
        dj.run(parts, params, cfg, 2000, walls=walls, bodies=bodies, callback=w.append, chunk_steps=250)
    gif = tmp_path / "run.gif"
    assert cli.main(["plot", str(path), "--animate", str(gif), "--color", "speed", "--every", "2"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 5  # frames 0, 2, 4, 6, 8 of 9
        im.seek(0)
        first = np.asarray(im.convert("RGB"), float)
        im.seek(4)
        last = np.asarray(im.convert("RGB"), float)
    assert np.abs(first - last).mean() > 0.1  # the discs moved
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.warns(UserWarning, match="ffmpeg is not installed"):
        written = plot.animate(read_trajectory(path), tmp_path / "run.mp4")
    assert written.endswith("run.gif") and not (tmp_path / "run.mp4").exists()
    assert not list(tmp_path.glob(".*part*"))  # no temporary file left behind
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        plot.animate(read_trajectory(path), tmp_path / "run.avi")


def test_running_mean_of_the_traces_keeps_its_ends():
    """The smoothing of the force traces averages what is there at the ends (a constant stays
    constant; a line stays a line inside), not zeros beyond them."""
    from dem_jax.plot import running_mean

    np.testing.assert_allclose(running_mean(np.full(50, 4.0), 7), 4.0, rtol=1e-12)
    line = np.arange(50.0)
    np.testing.assert_allclose(running_mean(line, 7)[3:-3], line[3:-3], rtol=1e-12)
    assert running_mean(line, 7)[0] == pytest.approx(np.mean(line[:4]))
