"""Contact models behind one protocol (:mod:`dem_jax.contact.base`), chosen by name with
``SimConfig.contact_model``. Registered here: "linear" (the seed's eqs. 2-3) and
"linear-rolling" (the same with an elastic-plastic rolling resistance)."""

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
from .linear import ContactParams, LinearSpringDashpot, collision_time, damping_ratio, pair_forces, with_mu_eps
from .rolling import LinearRolling, RollingParams

__all__ = [
    "ContactModel", "ContactParams", "ContactResponse", "Kinematics", "LinearRolling", "LinearSpringDashpot", "RollingParams",
    "check_model",
    "collision_time", "damping_ratio", "get_model", "make_params", "model_names", "model_of", "pair_forces",
    "register", "with_mu_eps",
]
