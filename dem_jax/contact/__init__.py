"""Contact models behind one protocol (:mod:`dem_jax.contact.base`), chosen by name with
``SimConfig.contact_model``. Registered here: "linear" (the seed's eqs. 2-3; 2-D and 3-D),
"linear-rolling" (the same with an elastic-plastic rolling resistance; 2-D) and "hertz"
(Hertz-Mindlin with LIGGGHTS-type damping; 3-D)."""

from .base import (
    ContactModel,
    ContactResponse,
    Kinematics,
    check_model,
    get_model,
    make_params,
    model_names,
    model_of,
    register,
)
from .hertz import HertzMindlin, HertzParams
from .linear import (
    ContactParams,
    LinearSpringDashpot,
    collision_time,
    coulomb_spring_3d,
    damping_ratio,
    pair_forces,
    with_mu_eps,
)
from .rolling import LinearRolling, RollingParams

__all__ = [
    "ContactModel", "ContactParams", "ContactResponse", "HertzMindlin", "HertzParams", "Kinematics", "LinearRolling", "LinearSpringDashpot", "RollingParams",
    "check_model",
    "collision_time", "coulomb_spring_3d", "damping_ratio", "get_model", "make_params", "model_names", "model_of", "pair_forces",
    "register", "with_mu_eps",
]
