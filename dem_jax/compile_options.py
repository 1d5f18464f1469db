"""Compiler options for the engine's forward programs (XLA:CPU).

XLA:CPU hands large reductions to YNNPACK by default, and a reduction handed over takes its
inputs materialised: the slot sums of the pair forces then write and re-read every (N, K)
term instead of fusing them with the force law. The forward options keep YNNPACK to dots
(``xla_cpu_experimental_ynn_fusion_type = LIBRARY_FUSION_TYPE_DOT``, the same programme as
``XLA_FLAGS=--xla_cpu_experimental_ynn_fusion_type=-reduce``). Forward programs run faster
with them and reverse mode slower (docs/performance.md), so only forward programs get them:
:func:`jit_forward` is ``jax.jit`` with these options, used by ``run``, ``run_ensemble``, the
calibration's forward evaluations and its forward-mode Jacobian. Programs you jit yourself
(``jax.grad`` of ``rollout``) keep XLA's defaults.

Set ``DEM_JAX_XLA_DEFAULTS=1`` to compile every program with XLA's defaults. On other backends,
or with an XLA that does not know the option, the options are empty.
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp

FORWARD_CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": "LIBRARY_FUSION_TYPE_DOT"}


@functools.lru_cache(maxsize=None)
def forward_options() -> dict:
    """The compiler options of forward programs on this process's default backend."""
    if os.environ.get("DEM_JAX_XLA_DEFAULTS", "") not in ("", "0") or jax.default_backend() != "cpu":
        return {}
    try:  # an XLA that renamed or dropped the option refuses it at compile time
        jax.jit(lambda x: x.sum(), compiler_options=FORWARD_CPU_OPTIONS).lower(jnp.zeros(2)).compile()
    except Exception:  # noqa: BLE001 - any refusal means: use the defaults
        return {}
    return dict(FORWARD_CPU_OPTIONS)


def jit_forward(fun, **kwargs):
    """``jax.jit(fun, **kwargs)`` compiled with :func:`forward_options` (for forward runs)."""
    return jax.jit(fun, compiler_options=forward_options(), **kwargs)
