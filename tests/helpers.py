"""Small builders shared by the tests."""

from dem_jax.scenarios.collision import disc_on_wall as wall_collision  # noqa: F401
from dem_jax.scenarios.collision import two_discs as two_disc_collision  # noqa: F401
