"""Head-on binary collisions recover the restitution they were set with (seed, section 2).

Known limit (docs/gotchas.md, measured with experiments/restitution_phase.py): the unclamped
model's attractive end force makes narrow bands of collision phases gain or lose one step of
that force, up to 16 % off at eps = 0.1; so the tests check one phase away from those bands and
the average over phases.
"""

import numpy as np
import pytest
from helpers import two_disc_collision, wall_collision

EPS = [0.1, 0.3, 0.5, 0.8, 0.95]
T_C = 5e-4  # every collision lasts this long (kn follows): one time step, one compiled run for all


@pytest.mark.parametrize("mass_ratio", [1.0, 3.0])
@pytest.mark.parametrize("eps", EPS)
def test_disc_disc_restitution_and_contact_time(eps, mass_ratio):
    e_out, duration = two_disc_collision(eps, mass_ratio=mass_ratio, steps_per_collision=25, gap_steps=2.5, contact_time=T_C)
    assert e_out == pytest.approx(eps, rel=0.01)
    assert duration == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("eps", EPS)
def test_disc_wall_restitution_and_contact_time(eps):
    e_out, duration = wall_collision(eps, steps_per_collision=25, gap_steps=2.5, contact_time=T_C)
    assert e_out == pytest.approx(eps, rel=0.01)
    assert duration == pytest.approx(1.0, rel=0.02)


PHASES = 2 + np.arange(16) / 16  # where in a step the contact begins


@pytest.mark.parametrize("steps_per_collision, eps", [(25, 0.5), (25, 0.8), (25, 0.95), (50, 0.1), (50, 0.5)])
def test_restitution_averaged_over_collision_phases(steps_per_collision, eps):
    e_out, duration = np.array([two_disc_collision(eps, steps_per_collision=steps_per_collision, gap_steps=g,
                                                   contact_time=T_C) for g in PHASES]).T
    assert np.mean(e_out) == pytest.approx(eps, rel=0.01)
    assert np.mean(duration) == pytest.approx(1.0, rel=0.02)
