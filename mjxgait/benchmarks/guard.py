"""Accuracy guard of ``python -m mjxgait.bench --guard N``: does a fast physics setting rank
candidates like a fine reference?

N parameter vectors around the config's initial parameters are simulated under the fast
setting (the config + ``--set`` overrides, e.g. ``sim.timestep=0.002``) and under the fine
reference: ``fine_timestep`` (0.5 ms), 50 solver and line-search iterations, and -- with
``ref_control="config"`` (default) -- the config's own control tick, so a coarser
``sim.control_dt`` is judged against the controller the config was made for
(``ref_control="fast"`` keeps the fast run's control tick: physics error only). Valid
settings: ``sim.control_dt`` a multiple of the timestep and ``sim.record_dt`` a multiple of
``sim.control_dt`` (else one ``error:`` line); e.g. 2 ms needs ``control_dt`` 0.002 or 0.01
at the default 10-ms record step. The pass criterion (:data:`GUARD_PASS`) is on the
population: fall-flag agreement, Spearman rank correlation of distance and of xcorr, and
the median distance difference; the fitness rank correlation is reported too.
"""
from __future__ import annotations

import numpy as np

from mjxgait.benchmarks.common import experiment, thetas

GUARD_TOL = {"distance_m": 0.10, "xcorr": 0.05}
GUARD_PASS = {"fell_agreement": 0.9, "distance_rank_corr": 0.9, "xcorr_rank_corr": 0.9,
              "distance_abs_diff_median": 0.10}
_FAST_KEYS = ("sim.timestep", "sim.iterations", "sim.ls_iterations", "sim.unroll")


def _rank_corr(a, b) -> float:
    """Spearman rank correlation (ties broken by order; nan if a side is constant)."""
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    if np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def _key(o: str) -> str:
    return o.split("=", 1)[0].strip()


def accuracy_guard(config, overrides, duration, n: int, fine_timestep: float = 0.0005,
                   model: str | None = None, ref_control: str = "config") -> dict:
    """Fast (configured) vs fine settings on n parameter vectors (see module doc).

    Per vector: |distance difference| and |xcorr difference| against ``GUARD_TOL``; the pass
    criterion :func:`guard_passes` is on the population."""
    import jax

    from mjxgait.core.errors import ConfigError
    if ref_control not in ("config", "fast"):
        raise ConfigError(f"guard reference control tick must be 'config' or 'fast', got {ref_control!r}")
    fast = experiment(config, overrides, duration, model)
    ts = min(float(fine_timestep), fast.gm.timestep)
    drop = _FAST_KEYS + (("sim.control_dt",) if ref_control == "config" else ())
    base = [o for o in overrides if _key(o) not in drop]
    fine_set = base + [f"sim.timestep={ts}", "sim.iterations=50", "sim.ls_iterations=50", "sim.unroll=1"]
    try:
        fine = experiment(config, fine_set, duration, model)
    except ConfigError as e:
        raise ConfigError(f"guard reference ({ts} s step): {e}") from None
    th = thetas(fast, n, seed=1, scale=0.1)
    out = {}
    for name, ex in (("fast", fast), ("fine", fine)):
        res, fit, terms = jax.device_get(ex.evaluate_jit(th))
        out[name] = {"distance": np.asarray(res.metrics.distance_m), "fell": np.asarray(res.metrics.fell),
                     "xcorr": np.asarray(terms["xcorr"]), "fitness": np.nan_to_num(np.asarray(fit), nan=-1e9)}
    dd = np.abs(out["fast"]["distance"] - out["fine"]["distance"])
    dx = np.abs(out["fast"]["xcorr"] - out["fine"]["xcorr"])
    tol_d, tol_x = GUARD_TOL["distance_m"], GUARD_TOL["xcorr"]
    g = {"n": n, "duration_s": duration, "config": config, "model": fast.gm.name,
         "overrides": list(overrides), "fast_timestep": fast.gm.timestep, "fine_timestep": ts,
         "fast_control_dt": fast.sim_cfg.control_dt, "fine_control_dt": fine.sim_cfg.control_dt,
         "ref_control": ref_control, "fine_iterations": 50,
         "distance_abs_diff_median": float(np.median(dd)), "distance_abs_diff_max": float(np.max(dd)),
         "xcorr_abs_diff_median": float(np.median(dx)), "xcorr_abs_diff_max": float(np.max(dx)),
         "fell_agreement": float(np.mean(out["fast"]["fell"] == out["fine"]["fell"])),
         "fell_fraction_fine": float(np.mean(out["fine"]["fell"])),
         "fell_fraction_fast": float(np.mean(out["fast"]["fell"])),
         "distance_rank_corr": _rank_corr(out["fast"]["distance"], out["fine"]["distance"]),
         "xcorr_rank_corr": _rank_corr(out["fast"]["xcorr"], out["fine"]["xcorr"]),
         "fitness_rank_corr": _rank_corr(out["fast"]["fitness"], out["fine"]["fitness"]),
         "within_tol_fraction": float(np.mean((dd <= tol_d) & (dx <= tol_x))),
         "tolerances": dict(GUARD_TOL), "pass_criteria": dict(GUARD_PASS)}
    g["pass"] = guard_passes(g)
    return g


def guard_passes(g: dict) -> bool:
    """The population criterion of :data:`GUARD_PASS` on a guard result (nan fails)."""
    return bool(g["fell_agreement"] >= GUARD_PASS["fell_agreement"]
                and g["distance_rank_corr"] >= GUARD_PASS["distance_rank_corr"]
                and g["xcorr_rank_corr"] >= GUARD_PASS["xcorr_rank_corr"]
                and g["distance_abs_diff_median"] <= GUARD_PASS["distance_abs_diff_median"])
