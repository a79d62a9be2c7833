"""Measures of the thesis's clinical experiments, from one run's trajectory (numpy).

All take the recorded time ``t`` (T,) [s], pelvis x ``px`` (T,) [m] and ``alive`` (T,)
bool of one candidate. Speeds are pelvis progress over a window divided by its length
[m/s] (a fall ends the window at the fall). Used by :mod:`mjxgait.output.thesis`.

- :func:`window_speed`: mean speed over [t0, t1].
- :func:`moving_speed`: trailing 1-s mean speed at every sample.
- :func:`fog_measures`: §5.3.3 freezing of gait (before / during / after, restart time).
- :func:`init_measures`: §5.4 gait initiation (mean speed after release, time to walk).
- :func:`stride_time_cv`: stride-to-stride variability of the stride time from the robust
  heel strikes (:mod:`mjxgait.analysis.gait.events`), the clinical "stride time CV".
"""
from __future__ import annotations

import math

import numpy as np


def _end(t: np.ndarray, alive: np.ndarray) -> float:
    """Last time the body was upright [s]."""
    return float(t[alive][-1]) if alive.any() else float(t[0])


def window_speed(t, px, alive, t0: float, t1: float) -> float | None:
    """Mean pelvis speed over [t0, t1] [m/s]; a fall inside the window ends it there
    (None if the body fell before t0)."""
    t, px, alive = np.asarray(t, float), np.asarray(px, float), np.asarray(alive, bool)
    t1 = min(t1, _end(t, alive))
    if t1 <= t0:
        return None
    x0, x1 = np.interp(t0, t, px), np.interp(t1, t, px)
    return float((x1 - x0) / (t1 - t0))


def moving_speed(t, px, window_s: float = 1.0) -> np.ndarray:
    """Trailing ``window_s`` mean speed (T,) [m/s] (NaN for the first window)."""
    t, px = np.asarray(t, float), np.asarray(px, float)
    dt = float(t[1] - t[0])
    n = max(1, int(round(window_s / dt)))
    v = np.full(t.shape, np.nan)
    v[n:] = (px[n:] - px[:-n]) / (n * dt)
    return v


def first_time_above(t, v, alive, t_from: float, threshold: float) -> float | None:
    """First time >= ``t_from`` at which ``v`` > ``threshold`` while upright [s], else None."""
    t, v, alive = np.asarray(t, float), np.asarray(v, float), np.asarray(alive, bool)
    ok = (t >= t_from) & alive & (v > threshold)
    return float(t[ok][0]) if ok.any() else None


def fog_measures(t, px, alive, *, t_on: float, t_off: float, frozen_from: float | None = None,
                 restart_speed: float = 0.8) -> dict:
    """Freezing of gait, theta_MLR = 5 over [t_on, t_off] (§5.3.3). ``speed_before``: mean
    over [t_on - 2, t_on]; ``speed_frozen``: over [frozen_from, t_off] (default t_on + 1.5:
    the body coasts for a while, as in the thesis's Fig. 5.24); ``speed_after``: from
    t_off + 2 to the end; ``restart_s``: time after release until the trailing 1-s mean
    speed exceeds ``restart_speed`` (None if never); ``fell``, ``fall_time_s``."""
    t, px, alive = np.asarray(t, float), np.asarray(px, float), np.asarray(alive, bool)
    frozen_from = t_on + 1.5 if frozen_from is None else frozen_from
    v1 = moving_speed(t, px)
    tr = first_time_above(t, v1, alive, t_off, restart_speed)
    return {
        "speed_before_m_s": window_speed(t, px, alive, max(float(t[0]), t_on - 2.0), t_on),
        "speed_frozen_m_s": window_speed(t, px, alive, frozen_from, t_off),
        "speed_after_m_s": window_speed(t, px, alive, t_off + 2.0, float(t[-1])),
        "frozen_window_s": [frozen_from, t_off],
        "restart_s": None if tr is None else tr - t_off,
        "restart_speed_m_s": restart_speed,
        "fell": not bool(alive.all()), "fall_time_s": _end(t, alive),
    }


def init_measures(t, px, alive, *, t_release: float, t_steady: float = 3.0,
                  walk_speed: float = 0.8) -> dict:
    """Gait initiation (§5.4): ``speed_standing``: mean before release; ``speed_steady``: from
    ``t_steady`` to the end; ``walk_s``: time after release until the trailing 1-s mean
    speed exceeds ``walk_speed``; ``fell``, ``fall_time_s``."""
    t, px, alive = np.asarray(t, float), np.asarray(px, float), np.asarray(alive, bool)
    v1 = moving_speed(t, px)
    tw = first_time_above(t, v1, alive, t_release, walk_speed)
    return {
        "speed_standing_m_s": window_speed(t, px, alive, float(t[0]), t_release),
        "speed_steady_m_s": window_speed(t, px, alive, t_steady, float(t[-1])),
        "steady_window_s": [t_steady, float(t[-1])],
        "walk_s": None if tw is None else tw - t_release, "walk_speed_m_s": walk_speed,
        "fell": not bool(alive.all()), "fall_time_s": _end(t, alive),
    }


def stride_time_cv(hs: np.ndarray, dt: float, n_samples: int, i_min: int = 0) -> float | None:
    """Coefficient of variation [1] of the stride times of both feet pooled, from heel-strike
    sample indices ``hs`` (2, K) (``n_samples`` or more = absent; strides starting before
    sample ``i_min`` are left out); None with < 3 strides."""
    times = []
    for row in np.asarray(hs):
        k = np.sort(row[(row < n_samples) & (row >= i_min)]).astype(float)
        times.extend(np.diff(k) * dt)
    times = np.asarray(times)
    if len(times) < 3 or not np.all(np.isfinite(times)):
        return None
    m = float(times.mean())
    return float(times.std(ddof=1) / m) if m > 0 and math.isfinite(m) else None


def is_monotonic(values, *, tol: float = 0.0) -> str | None:
    """"increasing", "decreasing" (allowing steps back of at most ``tol``), "constant"
    within ``tol``, or None (not monotonic or a value missing)."""
    v = [x for x in values]
    if any(x is None or not math.isfinite(float(x)) for x in v):
        return None
    d = np.diff(np.asarray(v, float))
    if np.all(np.abs(d) <= tol):
        return "constant"
    if np.all(d >= -tol):
        return "increasing"
    if np.all(d <= tol):
        return "decreasing"
    return None
