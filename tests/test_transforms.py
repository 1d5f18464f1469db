import jax.numpy as jnp
import numpy as np
import pytest

from calibration.transforms import ParameterSpace


def test_round_trip_and_ranges():
    space = ParameterSpace.of(["mu", "eps", "kn"])
    values = {"mu": 0.73, "eps": 0.42, "kn": 2.5e6}
    u = space.to_unconstrained(values)
    back = space.to_physical(jnp.asarray(u))
    for k, v in values.items():
        assert float(back[k]) == pytest.approx(v, rel=1e-6)
    # d p / d u against central differences of the forward map
    h = 1e-4
    for i, name in enumerate(space.names):
        e = np.zeros(3)
        e[i] = h
        fd = (float(space.to_physical(jnp.asarray(u + e))[name]) - float(space.to_physical(jnp.asarray(u - e))[name])) / (2 * h)
        assert space.jacobian_diag(u)[i] == pytest.approx(fd, rel=1e-3)


@pytest.mark.parametrize("values, needle", [({"mu": -0.1}, "mu: value -0.1"), ({"mu": float("nan")}, "mu: value nan")])
def test_out_of_range_values_name_the_parameter(values, needle):
    with pytest.raises(ValueError, match=needle):
        ParameterSpace.of(["mu"]).to_unconstrained(values)


def test_bad_spaces():
    with pytest.raises(ValueError, match="unknown parameter"):
        ParameterSpace.of(["friction"])
    with pytest.raises(ValueError, match="repeated"):
        ParameterSpace.of(["mu", "mu"])
    with pytest.raises(ValueError, match="at least one"):
        ParameterSpace.of([])
    with pytest.raises(ValueError, match="eps: value 1.0"):
        ParameterSpace.of(["eps"]).to_unconstrained({"eps": 1.0})
