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


CACHE_ENV = "DEM_JAX_CACHE"


def use_compilation_cache(path=None, min_compile_time_s: float = 1.0):
    """Keep compiled programs on disk (XLA's persistent compilation cache), so that a program
    compiled once, in this process or an earlier one, is read back instead of compiled again.

    ``path``: the folder; by default ``$DEM_JAX_CACHE``, else ``$XDG_CACHE_HOME/dem-jax/xla``
    (``~/.cache/dem-jax/xla``). ``DEM_JAX_CACHE=""`` turns the cache off. A folder already set in
    ``jax.config`` is kept. Programs that compile in under ``min_compile_time_s`` are not stored.
    The cache holds at most 4 GiB (least recently used programs go first). Call before the first
    compile. Returns the folder in use, or None when off. The command line calls it; a script
    that wants it calls it itself.
    """
    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    if path is None:
        path = os.environ.get(CACHE_ENV)
        if path is None:
            base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
            path = os.path.join(base, "dem-jax", "xla")
    if not path:
        return None
    path = str(path)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    # a size limit also turns on the cache's file lock, which processes sharing the folder need
    jax.config.update("jax_compilation_cache_max_size", 4 << 30)
    return path
