"""The 3-D engine against LAMMPS on identical cases (runs where Debian's ``lmp`` is installed:
``apt-get install lammps``). With LAMMPS' integration (``force_velocities="half-step"``) the two
codes take the same steps: outgoing velocities and spins agree to round-off."""

import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "experiments"))
import lammps_3d  # noqa: E402

LMP = lammps_3d.lammps_path()
pytestmark = [pytest.mark.slow, pytest.mark.skipif(LMP is None, reason="LAMMPS (lmp) is not installed")]


@pytest.mark.parametrize("steps_per_collision", [20, 50])
def test_head_on_restitution_equals_lammps(steps_per_collision):
    row = lammps_3d.restitution(steps_per_collision, 0.5, LMP)
    assert row["half-step"] == pytest.approx(row["lammps"], rel=1e-9)
    # the predicted velocities come closer to the restitution set than LAMMPS' half-step ones
    assert abs(row["predicted"] - 0.5) < abs(row["lammps"] - 0.5)


def test_oblique_impacts_equal_lammps():
    rows = lammps_3d.oblique_cases(LMP)
    assert len(rows) == 6
    for row in rows:
        assert row["velocity_change"] > 0.5, row  # the impact turned the motion
        assert row["vel_rel_diff"] < 1e-9 and row["omega_rel_diff"] < 1e-9, row
