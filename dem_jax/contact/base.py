"""The contact-model seam: one protocol every contact law implements, and a registry by name.

A contact model turns the geometry of a batch of contacts (:class:`dem_jax.particles.PairGeometry`)
and their relative motion (:class:`Kinematics`) into the normal and tangential force, the
per-slot history after the step and the power it dissipates. The force path
(:mod:`dem_jax.forces`) does the rest: gathering, geometry, assembling vectors and torques,
reducing over slots. ``SimConfig.contact_model`` names the model (static: choosing another
recompiles on purpose); its parameter pytree is the ``params`` every run takes.

A model's parameter pytree must carry ``gravity`` (2,) [m/s^2] ((3,) in 3-D; the body force
every model shares) and the material counts ``n_materials`` / ``n_wall_materials`` as properties.

In 3-D (spheres, :mod:`dem_jax.forces3d`) the same model answers through ``response_3d``:
there ``Kinematics.vt`` and ``w_rel`` are 3-vectors (trailing axis of 3), the history has the
trailing shape ``history_shape_3d`` and ``ContactResponse.ft`` is the tangential force vector.
A model that has no 3-D form leaves ``history_shape_3d`` None.
"""

from __future__ import annotations

import inspect
from typing import Any, ClassVar, Optional

import jax.numpy as jnp

from ..struct import pytree_dataclass


@pytree_dataclass
class Kinematics:
    """Relative motion of a batch of contacts, seen from particle i (the batch's shape).

    vn: [m/s] approach speed along the normal (> 0 closing).
    vt: [m/s] tangential slip speed of the partner's surface relative to i's, along
      t = (-n_y, n_x), spin included (3-D: the slip vector in the tangent plane, (..., 3)).
    w_rel: [rad/s] spin of the partner minus spin of i (a wall: its body's spin; 3-D: (..., 3)).
    m_eff: [kg] reduced mass m_i m_j / (m_i + m_j) (a wall: m_i).
    """

    vn: jnp.ndarray
    vt: jnp.ndarray
    w_rel: jnp.ndarray
    m_eff: jnp.ndarray


@pytree_dataclass
class ContactResponse:
    """What a model returns for a batch of contacts (zero where not touching).

    fn: [N] normal force, repulsive > 0 (the force on i is -fn n + ft t).
    ft: [N] signed tangential force along t (3-D: the tangential force vector on i, (..., 3)).
    history: the slot history after this step (the batch's shape + ``history_shape``).
    dissipation: [W] power dissipated in the contact.
    torque: [N m] an extra torque on i (a rolling resistance), or None.
    """

    fn: jnp.ndarray
    ft: jnp.ndarray
    history: jnp.ndarray
    dissipation: jnp.ndarray
    torque: Optional[jnp.ndarray] = None


class ContactModel:
    """The protocol of a contact law. Subclass it, set the class attributes, implement the
    static methods and :func:`register` an instance.

    name: the name ``SimConfig.contact_model`` uses.
    params_type: its parameter pytree (traced, differentiable leaves).
    history_shape: trailing shape of the per-slot history in 2-D (() for a scalar spring);
      None where the model has no 2-D form.
    history_shape_3d: the same in 3-D ((3,) for a tangential spring vector); None where the
      model has no 3-D form.
    """

    name: ClassVar[str]
    params_type: ClassVar[type]
    history_shape: ClassVar[Optional[tuple]] = ()
    history_shape_3d: ClassVar[Optional[tuple]] = None

    def make_params(self, **kwargs):
        """The model's parameter pytree from keyword values (scalars broadcast to tables)."""
        raise NotImplementedError

    def validate(self, params) -> None:
        """Host check of concrete parameters: ValueError naming the field and its range."""
        raise NotImplementedError

    def pair_values(self, params, mat_i, mat_j) -> Any:
        """Per-contact parameters of particle-particle contacts of materials (mat_i, mat_j)."""
        raise NotImplementedError

    def wall_values(self, params, mat_p, mat_w) -> Any:
        """Per-contact parameters of particle-wall contacts (particle, wall materials)."""
        raise NotImplementedError

    def response(self, values, geometry, kin: Kinematics, history, dt) -> ContactResponse:
        """The forces of a batch of contacts from their geometry, kinematics and history."""
        raise NotImplementedError

    def elastic_energy(self, values, geometry, history):
        """[J] energy stored in each contact (zero where not touching)."""
        raise NotImplementedError

    def response_3d(self, values, geometry, kin: Kinematics, history, dt) -> ContactResponse:
        """The 3-D forces of a batch of sphere contacts (:class:`dem_jax.particles.spheres.SphereGeometry`)."""
        raise NotImplementedError(f"contact model {self.name!r} has no 3-D form")

    def elastic_energy_3d(self, values, geometry, history):
        """[J] energy stored in each 3-D contact (zero where not touching)."""
        raise NotImplementedError(f"contact model {self.name!r} has no 3-D form")

    def shortest_collision_time(self, params, m_eff: float, r_eff: Optional[float] = None,
                                speed: Optional[float] = None) -> float:
        """[s] the shortest collision of reduced mass ``m_eff`` [kg] this model's parameters
        allow (host, concrete): the stable-step rule divides it. A law whose collision time
        depends on size and impact speed (Hertz) also takes the smallest effective radius
        ``r_eff`` [m] and the largest approach speed ``speed`` [m/s]."""
        raise NotImplementedError

    def history_shape_for(self, dim: int) -> tuple:
        """The history's trailing shape in ``dim`` dimensions; a ValueError where the model has
        no form in that dimension."""
        shape = _history_shape(self, dim)
        if shape is None:
            raise ValueError(f"contact model {self.name!r} has no {dim}-D form; the models with one are "
                             f"{[m for m in model_names() if _history_shape(_MODELS[m], dim) is not None]}")
        return shape

    def parameter_names(self) -> list[str]:
        return [p for p in inspect.signature(self.make_params).parameters if p != "dtype"]


def _history_shape(model: ContactModel, dim: int):
    return model.history_shape if dim == 2 else model.history_shape_3d


_MODELS: dict[str, ContactModel] = {}


def register(model: ContactModel) -> ContactModel:
    """Make ``model`` selectable by ``SimConfig.contact_model = model.name``."""
    if model.name in _MODELS and type(_MODELS[model.name]) is not type(model):
        raise ValueError(f"a contact model named {model.name!r} is registered already")
    _MODELS[model.name] = model
    return model


def model_names() -> list[str]:
    return sorted(_MODELS)


def get_model(name: str) -> ContactModel:
    """The registered model called ``name``; a ValueError lists the known ones."""
    try:
        return _MODELS[name]
    except KeyError:
        raise ValueError(f"unknown contact model {name!r}; the registered models are {model_names()}") from None


def model_of(params) -> ContactModel:
    """The registered model whose parameter pytree ``params`` is."""
    for model in _MODELS.values():
        if isinstance(params, model.params_type):
            return model
    raise ValueError(f"{type(params).__name__} is not the parameter pytree of any registered contact model "
                     f"({model_names()})")


def make_params(model: str = "linear", **kwargs):
    """The parameter pytree of the contact model called ``model``; a keyword the model does not
    take is refused with the model's name and the parameters it has."""
    m = get_model(model)
    known = m.parameter_names()
    unknown = [k for k in kwargs if k not in known and k != "dtype"]
    if unknown:
        raise ValueError(f"contact model {model!r} has no parameter {', '.join(map(repr, unknown))}; "
                         f"its parameters are {known}")
    return m.make_params(**kwargs)


def check_model(params, config) -> ContactModel:
    """The model ``config.contact_model`` names, after checking that ``params`` is its pytree."""
    model = get_model(config.contact_model)
    if not isinstance(params, model.params_type):
        raise ValueError(
            f"SimConfig.contact_model={config.contact_model!r} takes {model.params_type.__name__} "
            f"(parameters {model.parameter_names()}), got {type(params).__name__}; build it with "
            f"dem_jax.contact.make_params({config.contact_model!r}, ...) or choose the matching model")
    return model
