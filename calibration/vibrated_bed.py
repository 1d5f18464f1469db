"""The vibrated bed (:mod:`dem_jax.scenarios.vibrated_bed`) as a calibration model: its
outcomes h/d and <v^2> over an ensemble of particle sets, the eps experiment of the joint
calibration."""

from __future__ import annotations

from typing import Mapping, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from dem_jax.compile_options import jit_forward
from dem_jax.contact import with_mu_eps
from dem_jax.ensemble import stack
from dem_jax.errors import raise_failed
from dem_jax.scenarios import vibrated_bed as vb
from dem_jax.simulate import init_state, rollout

from .model import Evaluation
from .transforms import ParameterSpace


class VibratedBedModel:
    """The vibrated bed's outcomes (h/d, <v^2>; dem_jax.scenarios.vibrated_bed) over an ensemble of
    particle sets, as a calibration model: ``predict(u)`` runs every member in one vmapped,
    jitted program. Fitted names among mu, eps (wall values tied to them); ``fixed`` gives
    the others."""

    def __init__(self, bed, keys: Sequence, space: ParameterSpace, fixed: Optional[Mapping[str, float]] = None,
                 dtype=None):
        unknown = [n for n in space.names if n not in ("mu", "eps")]
        if unknown:
            raise ValueError(f"VibratedBedModel fits mu and eps only; got {unknown}")
        self.bed, self.space, self.fixed = bed, space, dict(fixed or {})
        self.n_members, self.n_calls = len(keys), 0
        beds = [vb.prepare(bed, k, dtype) for k in keys]
        walls, bodies = vb.bed_walls(bed, beds[0].pos.dtype)
        cfg = vb.config_for(bed, beds[0], walls)
        p0 = vb.bed_params(bed, dtype=beds[0].pos.dtype)
        self.states, self.config = stack([init_state(b, walls, p0, cfg, bodies) for b in beds], cfg)

        def members(u):
            v = {"mu": bed.mu, "eps": bed.eps, **self.fixed, **space.to_physical(u)}
            params = with_mu_eps(p0, v["mu"], v["eps"])

            def one(state):
                final, rec = rollout(state, params, self.config, bed.n_steps, observe=vb.observe,
                                     record_every=bed.record_every)
                return vb.outcomes(bed, rec), final.diag

            return jax.vmap(one)(self.states)

        self._members = jit_forward(members)

    def predict(self, u) -> Evaluation:
        h, diag = self._members(jnp.asarray(u, self.states.particles.pos.dtype))
        self.n_calls += self.n_members
        raise_failed(diag, self.config, f"vibrated bed at {self.space.to_physical(np.asarray(u))}")
        return Evaluation(np.asarray(u, float), np.asarray(h, float))
