import os
from pathlib import Path

import jax

# Physics and gradient checks run in float64; float32 is exercised by the benchmarks and
# by tests that ask for it explicitly.
jax.config.update("jax_enable_x64", True)

from dem_jax.compile_options import CACHE_ENV, use_compilation_cache  # noqa: E402

# Compiling, not running, is most of the suite's time (a run's program takes seconds to compile
# and milliseconds to run at test sizes): the persistent compilation cache reads back a program
# compiled before (another module, the slow run after the default one, a subprocess). Keyed on
# the program and the compiler, it cannot change a result. DEM_JAX_CACHE sets the folder
# (default .jax_cache in the checkout); DEM_JAX_CACHE="" turns it off.
os.environ.setdefault(CACHE_ENV, str(Path(__file__).resolve().parent.parent / ".jax_cache"))
use_compilation_cache(min_compile_time_s=0.5)


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module. The suite compiles hundreds of
    programs in one process; kept alive together they end in a segfault inside XLA's compiler
    (seen twice at the suite's last module, each module passing alone)."""
    yield
    jax.clear_caches()
