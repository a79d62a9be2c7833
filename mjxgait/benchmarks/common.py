"""Shared helpers of the ``mjxgait.bench`` modules: experiment construction from a config
and overrides, parameter vectors around a config's initial parameters, and wall-clock
timing of a jitted function (first call incl. compile, median of later calls)."""
from __future__ import annotations

import time

import numpy as np


def experiment(config, overrides, duration, model: str | None = None):
    """``build_experiment`` of ``config`` + ``overrides`` + ``duration_s`` (+ ``model``)."""
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    extra = [f"duration_s={duration}"] + ([f"model={model!r}".replace("'", '"')] if model else [])
    cfg = load_config(config, list(overrides) + extra)
    return build_experiment(cfg)


def thetas(ex, n, seed=0, scale=0.05):
    """(n, n_free) float32: row 0 the config's initial parameters (shipped, if they fit the
    spec, else the defaults), the others Gaussian around them with std ``scale`` of each
    parameter's range, clipped to the bounds."""
    rng = np.random.default_rng(seed)
    lo, hi = ex.spec.lower(), ex.spec.upper()
    from mjxgait.core.params import ParamError
    try:
        base = ex.initial_theta()          # shipped parameters of the config, if they fit
    except ParamError:
        base = ex.spec.defaults(free_only=True)
    th = base + scale * (hi - lo) * rng.standard_normal((n, len(base)))
    th[0] = base
    return np.clip(th, lo, hi).astype(np.float32)


def peak_bytes():
    import jax
    try:
        st = jax.devices()[0].memory_stats() or {}
        return st.get("peak_bytes_in_use")
    except Exception:
        return None


def time_fn(f, x, reps: int) -> tuple[float, float]:
    """(wall of the first call [s], incl. compile; median wall of ``reps`` more calls [s]) of
    ``f(x)``, each later call on a slightly shifted input so no result is reused."""
    import jax
    t0 = time.perf_counter()
    jax.block_until_ready(f(x))
    first = time.perf_counter() - t0
    times = []
    for r in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(x + 1e-6 * (r + 1)))
        times.append(time.perf_counter() - t0)
    return first, float(np.median(times))
