import jax

# Physics and gradient checks run in float64; float32 is exercised by the benchmarks and
# by tests that ask for it explicitly.
jax.config.update("jax_enable_x64", True)


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module. The suite compiles hundreds of
    programs in one process; kept alive together they end in a segfault inside XLA's compiler
    (seen twice at the suite's last module, each module passing alone)."""
    yield
    jax.clear_caches()
