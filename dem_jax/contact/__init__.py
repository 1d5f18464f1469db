"""Contact models behind one protocol (:mod:`dem_jax.contact.base`), chosen by name with
``SimConfig.contact_model``. Registered here: "linear" (the seed's eqs. 2-3)."""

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

__all__ = [
    "ContactModel", "ContactParams", "ContactResponse", "Kinematics", "LinearSpringDashpot", "check_model",
    "collision_time", "damping_ratio", "get_model", "make_params", "model_names", "model_of", "pair_forces",
    "register", "with_mu_eps",
]
