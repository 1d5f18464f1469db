"""Timing shared by the benchmarks: interleaved rounds, best of each."""

from __future__ import annotations

import time

import jax


def best_of(compiled: dict, args: tuple, rounds: int) -> dict:
    """{key: best wall time [s]} of each compiled programme ``compiled[key](*args)`` over
    ``rounds`` interleaved rounds: every round calls each programme once, so the programmes
    share the machine's load and their ratios compare runs made side by side."""
    best = dict.fromkeys(compiled, float("inf"))
    for _ in range(rounds):
        for key, c in compiled.items():
            t0 = time.perf_counter()
            jax.block_until_ready(c(*args))
            best[key] = min(best[key], time.perf_counter() - t0)
    return best
