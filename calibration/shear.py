"""The shear tester as a calibration model: an ensemble of prepared samples, the effective
friction nu per load state as a function of the fitted parameters, and its Jacobian.

The Jacobian is forward mode (``jax.jacfwd``, O(1) memory for the few fitted parameters)
through runs with a finite gradient memory (:func:`dem_jax.simulate.rollout`): exact
derivatives of a whole chaotic run grow without bound, and the truncated one is finite but
biased low (docs/calibration.md, ``experiments/shear_gradient.py``). So it serves the fit as
a descent direction (Adam normalises the step size), and uncertainties use the
finite-difference Jacobian of the ensemble mean (:func:`calibration.fit.fd_jacobian`).
"""

from __future__ import annotations

import dataclasses
from typing import Mapping, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from dem_jax import plot
from dem_jax.compile_options import jit_forward
from dem_jax.ensemble import dividing_devices, member_sharding, stack_members
from dem_jax.errors import adapted_config, merged_flags, raise_failed, worst
from dem_jax.scenarios import shear_cell_3d
from dem_jax.scenarios import shear_tester as st
from dem_jax.simulate import resize

from .model import Evaluation, Experiment
from .reference import SEED_REFERENCE, SHEAR_FORMAT, SYNTHETIC_REFERENCE_3D
from .transforms import ParameterSpace

GRADIENT_MEMORY = 100.0  # [steps], see the module docstring


def _value_and_aux(out):
    nu, flags = out
    return nu, (nu, flags)


class ShearModel:
    """nu_k(theta) of the shear tester, averaged over an ensemble of particle sets.

    tester: the protocol (its ``loads`` are the reference's). keys: one jax.random key per
    sample (the particle sets). space: the fitted parameters. fixed: physical values of
    the tester parameters that are not fitted (``mu_wall`` defaults to ``mu``: the seed's
    single surface friction; ``eps`` to tester.eps). smooth: the soft averaging window
    (see :func:`~dem_jax.scenarios.shear_tester.stage_weights`).
    """

    def __init__(self, tester: st.ShearTester, keys: Sequence, space: ParameterSpace,
                 fixed: Optional[Mapping[str, float]] = None, smooth: float = 0.02,
                 gradient_memory: float = GRADIENT_MEMORY, progress: bool = False):
        self.tester, self.space, self.smooth = tester, space, float(smooth)
        self.fixed = dict(fixed or {})
        clash = set(self.fixed) & set(space.names)
        if clash:
            raise ValueError(f"ShearModel: {sorted(clash)} both fitted and fixed")
        self.gradient_memory = gradient_memory
        self.states, self.config = st.prepare_ensemble(tester, keys, progress=progress)
        self.n_members = len(keys)
        self._setup()

    def _setup(self):
        self.n_calls = 0  # simulator runs (one per member per evaluation)
        self.adaptations = getattr(self, "adaptations", [])  # config changes made after failed runs
        # the members sharded over the devices that divide them (use_cpu_cores: one per core)
        sharding = member_sharding(self.n_members, dividing_devices(self.n_members))
        if sharding is not None:
            self.states = jax.device_put(self.states, sharding)
        self._predict = jit_forward(self._members)
        # forward mode batched over the members: the options help it too (1.1-1.3x, benchmarks/calibration_cost.py)
        self._jacobian = jit_forward(jax.jacfwd(lambda states, u: _value_and_aux(self._members(states, u)), argnums=1,
                                                has_aux=True))

    def with_space(self, space: ParameterSpace, fixed: Optional[Mapping[str, float]] = None) -> "ShearModel":
        """The same samples (no new preparation) with other fitted parameters."""
        other = object.__new__(ShearModel)
        other.__dict__.update({k: v for k, v in self.__dict__.items() if not k.startswith("_")})
        other.space, other.fixed = space, dict(fixed or {})
        other._setup()
        return other

    def trace(self, u, member: int = 0) -> dict:
        """The force trace of one sample at u (host arrays): time [s], shear [N], normal [N]
        (carried by the sample), load [N] (applied), lid_y [m], plate (R, 2) [N]."""
        params = self.contact_params(jnp.asarray(u))
        state = jax.tree_util.tree_map(lambda a: a[member], self.states)
        final, rec = jax.jit(lambda s, p: st.shear_run(self.tester, s, p, self.config))(state, params)
        self.n_calls += 1
        raise_failed(final.diag, self.config, "shear tester trace", (0, self.tester.n_steps))
        rec = {k: np.asarray(v) for k, v in rec.items()}
        t = (np.arange(rec["shear"].shape[0]) + 1) * self.tester.record_every * self.tester.dt
        stage = np.minimum((t / (self.tester.steps_per_stage * self.tester.dt)).astype(int), len(self.tester.loads) - 1)
        return {"time": t, "load": np.asarray(self.tester.loads)[stage], **rec}

    @property
    def tied(self) -> dict:
        """{parameter: the one it follows}: the wall friction follows mu unless fitted or fixed."""
        return {"mu_wall": "mu"} if "mu_wall" not in self.space.names and "mu_wall" not in self.fixed else {}

    def all_values(self, values) -> dict:
        """Every tester parameter at the fitted ``values`` (the walls' at their tied values;
        mu_r where the tester has rolling friction)."""
        v = {"mu": None, "mu_wall": None, "eps": self.tester.eps, "eps_wall": None, "kn": self.tester.kn}
        v.update(self.fixed)
        v.update(values)
        v["mu_wall"] = v["mu"] if v["mu_wall"] is None else v["mu_wall"]
        v["eps_wall"] = v["eps"] if v["eps_wall"] is None else v["eps_wall"]
        if self.tester.mu_r is not None:
            v.setdefault("mu_r", self.tester.mu_r)
        return v

    def physical(self, u) -> dict:
        """All tester parameters at u: fitted ones from u, the rest fixed or defaults."""
        values = dict(self.fixed)
        values.update(self.space.to_physical(u))
        return values

    def contact_params(self, u):
        v = self.physical(u)
        return st.tester_params(self.tester, mu=v["mu"], mu_wall=v.get("mu_wall"), eps=v.get("eps"),
                                eps_wall=v.get("eps_wall"), kn=v.get("kn"), mu_r=v.get("mu_r"))

    def _members(self, states, u):
        """(nu (M, L), Diagnostics (M,)) of the members ``states`` at u; pure, jittable."""
        params = self.contact_params(u)

        def one(state):
            final, rec = st.shear_run(self.tester, state, params, self.config, gradient_memory=self.gradient_memory)
            return st.effective_friction(self.tester, rec["shear"], rec["normal"], self.smooth), final.diag

        return jax.vmap(one)(states)

    def _safer(self, diag) -> bool:
        """After a failed run: adapt the config so that the same run can succeed (a capacity
        that overflowed grows, a skin that was exceeded gets rebuilds twice as often) and
        return True; False when nothing can be adapted (NaN, escape without a skin breach)."""
        flags = merged_flags(diag.flags)
        config = adapted_config(self.config, worst(diag), skin=True)
        if config is None:
            return False
        fields = ("rebuild_every", "max_neighbors", "max_wall_contacts")
        changed = ", ".join(f"{k}={getattr(config, k)}" for k in fields if getattr(config, k) != getattr(self.config, k))
        self.adaptations.append(f"{flags!r} -> {changed}")
        self.config = config
        self.states = _resize_all(self.states, config)  # the protocol (tester) is unchanged
        n_calls = self.n_calls
        self._setup()
        self.n_calls = n_calls
        return True

    def _call(self, which: str, u):
        """Run ``_predict`` or ``_jacobian`` at u; on a failed run adapt and retry (up to 3 times)."""
        for _ in range(4):
            out = getattr(self, which)(self.states, jnp.asarray(u))
            diag = out[1] if which == "_predict" else out[1][1]
            self.n_calls += self.n_members
            if not merged_flags(diag.flags):
                return out
            if not self._safer(diag):
                break
        raise_failed(diag, self.config, f"shear tester at {self.physical(np.asarray(u))}", (0, self.tester.n_steps))

    def predict(self, u) -> Evaluation:
        nu, _ = self._call("_predict", u)
        return Evaluation(np.asarray(u, float), np.asarray(nu, float))

    def evaluate(self, u) -> Evaluation:
        """nu and its Jacobian d nu / d u (forward mode, finite gradient memory)."""
        jac, (nu, _) = self._call("_jacobian", u)
        return Evaluation(np.asarray(u, float), np.asarray(nu, float), np.asarray(jac, float))


def _resize_all(states, config):
    """Resize each member's contact slots to ``config`` (host loop over members, on one device)."""
    states = jax.device_put(states, jax.devices()[0])
    n = states.step.shape[0]
    members = [resize(jax.tree_util.tree_map(lambda a: a[i], states), config) for i in range(n)]
    return stack_members(members)


# ---- the experiment (dem-jax calibrate shear-tester [--dim 3]) ------------------------------


def _with_loads(tester, ref):
    return dataclasses.replace(tester, loads=tuple(float(v) for v in ref.conditions))


def _model(tester, keys, space, progress=False) -> ShearModel:
    fixed = {"eps": tester.eps} if "eps" not in space.names else {}
    return ShearModel(tester, keys, space, fixed=fixed, progress=progress)


def _starts(name, tester) -> tuple:
    """The two default starts of a fitted parameter (kn: half and twice the tester's; the 3-D
    cell's friction from 0.2 and 0.8, either side of its shipped reference's 0.4)."""
    friction = (0.2, 0.8) if tester.dim == 3 else (0.4, 1.0)
    return {"mu": friction, "mu_wall": friction, "eps": (0.3, 0.8), "eps_wall": (0.3, 0.8),
            "kn": (0.5 * tester.kn, 2.0 * tester.kn), "mu_r": (0.05, 0.3)}[name]


def _describe(tester) -> str:
    kind = ("spheres" if tester.dim == 3 else "discs" if tester.round
            else f"super-ellipses (A = {tester.aspect:g}, n = {tester.sharpness:g})")
    return f"{tester.n_particles} {kind} ({tester.n_steps} shear steps each, dt = {tester.dt:.3g} s)"


def _trace_figure(out, model: ShearModel, u) -> list:
    """shear_trace.png: sample 0's force trace at u (one run)."""
    tester, trace = model.tester, model.trace(u)
    disp = trace["time"] * tester.shear_speed * 1e3
    edges = np.arange(1, len(tester.loads)) * tester.stage_shear * 1e3
    values = ", ".join(f"{k}={float(v):.3f}" for k, v in model.space.to_physical(u).items())
    plot.save(plot.plot_shear_trace(disp, trace["shear"], trace["normal"], edges, load=trace["load"],
                                    title=f"sample 0 at {values}"), out / "shear_trace.png")
    return ["shear_trace.png"]


_SHEAR = dict(
    format=SHEAR_FORMAT, conditions=lambda tester: tester.loads, with_reference=_with_loads, model=_model,
    starts=_starts, describe=_describe, figures=_trace_figure, required=("mu",), tangent=True, setup_name="tester",
    required_reason="the particle friction mu must be among the fitted parameters (mu_wall, eps, eps_wall, kn "
                    "can be fitted alongside it)",
)
SHEAR_TESTER = Experiment(
    name="shear-tester", summary="the seed's wall-friction shear tester (section 12): nu = shear / normal force per load state",
    default_reference=SEED_REFERENCE, parameters=("mu", "mu_wall", "eps", "eps_wall", "kn", "mu_r"),
    setup=lambda quick=False: st.quick_tester() if quick else st.ShearTester(),
    read_config=st.read_tester, config_text=st.tester_text,
    units=lambda tester: "forces in N on discs of length tester.depth; nu dimensionless", **_SHEAR,
)
SHEAR_CELL_3D = Experiment(
    name="shear-tester", summary="the 3-D wall-friction cell of spheres: nu per load state", dim=3,
    default_reference=SYNTHETIC_REFERENCE_3D, parameters=("mu", "mu_wall", "eps", "eps_wall", "kn", "mu_r"),
    setup=lambda quick=False: shear_cell_3d.quick_cell() if quick else shear_cell_3d.ShearCell3D(),
    read_config=shear_cell_3d.read_cell, config_text=shear_cell_3d.cell_text,
    units=lambda cell: "forces in N on spheres; nu dimensionless", **_SHEAR,
)
