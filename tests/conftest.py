import jax

# Physics and gradient checks run in float64; float32 is exercised by the benchmarks and
# by tests that ask for it explicitly.
jax.config.update("jax_enable_x64", True)
