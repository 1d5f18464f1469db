"""Head-on binary collisions recover the restitution they were set with (seed, section 2).

Known limit (measured, see the issue note): at 25 steps per collision the unclamped model's
attractive end force makes a few collision phases lose or gain one step of that force; at
eps = 0.1 one phase in eight is off by up to 16 %, at eps >= 0.4 all phases stay within 1 %.
At 50 steps per collision (the top of the seed's 20-50 range) every phase is within 0.2 %.
"""

import pytest

from helpers import two_disc_collision, wall_collision

EPS = [0.1, 0.3, 0.5, 0.8, 0.95]


@pytest.mark.parametrize("mass_ratio", [1.0, 3.0])
@pytest.mark.parametrize("eps", EPS)
def test_disc_disc_restitution_and_contact_time(eps, mass_ratio):
    e_out, duration = two_disc_collision(eps, mass_ratio=mass_ratio, steps_per_collision=25, gap_steps=2.5)
    assert e_out == pytest.approx(eps, rel=0.01)
    assert duration == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("eps", EPS)
def test_disc_wall_restitution_and_contact_time(eps):
    e_out, duration = wall_collision(eps, steps_per_collision=25, gap_steps=2.5)
    assert e_out == pytest.approx(eps, rel=0.01)
    assert duration == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("eps", [0.5, 0.8, 0.95])
@pytest.mark.parametrize("gap_steps", [2.0, 2.25, 2.5, 2.75])
def test_restitution_does_not_depend_on_collision_phase(eps, gap_steps):
    e_out, _ = two_disc_collision(eps, steps_per_collision=25, gap_steps=gap_steps)
    assert e_out == pytest.approx(eps, rel=0.01)


@pytest.mark.parametrize("gap_steps", [2.0, 2.25, 2.5, 2.75, 2.875])
def test_low_restitution_is_phase_independent_at_50_steps(gap_steps):
    e_out, duration = two_disc_collision(0.1, steps_per_collision=50, gap_steps=gap_steps)
    assert e_out == pytest.approx(0.1, rel=0.01)
    assert duration == pytest.approx(1.0, rel=0.02)
