"""Head-on binary collisions recover the restitution they were set with (seed, section 2).

Known limit (measured with experiments/restitution_phase.py): the unclamped model's attractive
end force makes a few collision phases gain or lose one step of that force. At 25 steps per
collision eps = 0.1 is 16 % off at one phase in eight (eps >= 0.3 within 1 % at every phase);
at 50 steps eps = 0.1 is within 0.2 % at every phase but eps = 0.5 is 2.9 % off at one phase.
The phase tests below cover what holds.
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
