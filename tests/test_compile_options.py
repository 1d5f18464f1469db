"""The forward programs' compiler options: in effect where the engine compiles, the same physics
as XLA's defaults, and off on request; the persistent compilation cache across processes."""

import os
import re
import subprocess
import sys

import jax
import numpy as np
import pytest

import dem_jax as dj
from dem_jax import compile_options
from dem_jax.simulate import _compiled_chunk


def _bed():
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(1), 200, (0.0, 0.0), 0.02, 0.8e-3, 1.2e-3, gap=0.0)
    parts = parts.replace(vel=0.01 * jax.random.normal(jax.random.PRNGKey(2), parts.vel.shape))
    walls = dj.box_walls((0.0, 0.0), (0.02, 0.03))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.021, 0.031), rebuild="fixed",
                         rebuild_every=10, walls=walls)
    return jax.jit(dj.init_state, static_argnums=3)(parts, walls, params, cfg), params, cfg


def _program(hlo_text):
    """Compiled HLO text without its source locations (a program read back from the compilation
    cache lists them in another order)."""
    blocks = [b for b in hlo_text.split("\n\n")
              if b.split("\n", 1)[0] not in ("FileNames", "FunctionNames", "FileLocations", "StackFrames")]
    return re.sub(r", metadata=\{[^{}]*\}", "", "\n\n".join(blocks))


@pytest.mark.slow
def test_run_compiles_with_the_forward_options_and_matches_the_defaults():
    state, params, cfg = _bed()
    n = 400
    chunk = _compiled_chunk(cfg, n, None, None)
    lowered = chunk.lower(state, params)
    opts = compile_options.forward_options()
    # the run's programme is the one compiled with the options (not the default one)
    assert _program(lowered.compile().as_text()) == _program(lowered.compile(compiler_options=opts).as_text())
    if jax.default_backend() == "cpu":
        assert opts == compile_options.FORWARD_CPU_OPTIONS  # this XLA knows the option
    fast, _ = chunk(state, params)
    plain, _ = jax.jit(lambda s, p: dj.rollout(s, p, cfg, n))(state, params)
    assert int(fast.diag.flags) == 0
    moved = np.abs(np.asarray(plain.particles.pos - state.particles.pos)).max()
    assert moved > 1e-5  # the bed moved
    # another summation order, the same run: differences stay at round-off over 400 steps
    np.testing.assert_allclose(np.asarray(fast.particles.pos), np.asarray(plain.particles.pos), rtol=0, atol=1e-9 * moved)


def test_the_defaults_on_request(monkeypatch):
    compile_options.forward_options.cache_clear()
    try:
        monkeypatch.setenv("DEM_JAX_XLA_DEFAULTS", "1")
        assert compile_options.forward_options() == {}
        monkeypatch.setenv("DEM_JAX_XLA_DEFAULTS", "0")
        compile_options.forward_options.cache_clear()
        assert compile_options.forward_options() == (compile_options.FORWARD_CPU_OPTIONS if jax.default_backend() == "cpu" else {})
    finally:
        compile_options.forward_options.cache_clear()


CACHED_PROGRAM = """
import jax, jax.numpy as jnp
from dem_jax.compile_options import use_compilation_cache
print(use_compilation_cache(min_compile_time_s=0))
jax.config.update("jax_log_compiles", True)  # cache hits go to stderr
jax.jit(lambda x: jnp.sin(x).sum() * 3.0)(jnp.ones(7)).block_until_ready()
"""


def _cached_program(cache):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["DEM_JAX_CACHE"] = cache
    out = subprocess.run([sys.executable, "-c", CACHED_PROGRAM], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip(), "Persistent compilation cache hit" in out.stderr


def test_a_second_process_reads_its_compiled_program_from_the_cache(tmp_path):
    folder = str(tmp_path / "xla")
    assert _cached_program(folder) == (folder, False)  # compiled and stored
    assert list((tmp_path / "xla").glob("*-cache"))
    assert _cached_program(folder) == (folder, True)  # read back
    assert _cached_program("") == ("None", False)  # turned off
