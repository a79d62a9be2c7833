"""Rhythm analysis of recorded signals (NumPy, host side): FFT peak and median-crossing
frequencies, piecewise-constant drive segments, and the single-joint frequency law (Eq. 5.1)."""
from __future__ import annotations

import math

import numpy as np

from mjxgait.spinal.neurons import eq51_frequency  # noqa: F401  (re-exported; the law is the RG's)


def dominant_frequency(x: np.ndarray, dt: float, skip: int = 0,
                       band: tuple[float, float] | None = None) -> float:
    """Frequency [Hz] of the largest non-DC FFT peak of ``x`` (T,) after ``skip`` samples
    (only within ``band`` = (f_lo, f_hi) [Hz] if given), refined by parabolic
    interpolation; NaN for a flat signal."""
    x = np.asarray(x, np.float64)[skip:]
    if len(x) < 8 or not np.all(np.isfinite(x)) or np.std(x) < 1e-9:
        return float("nan")
    n = 8 * len(x)
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), n=n))
    if band is None:
        k = int(np.argmax(spec[1:]) + 1)
    else:
        f = np.arange(len(spec)) / (n * dt)
        inside = np.nonzero((f >= band[0]) & (f <= band[1]) & (np.arange(len(spec)) > 0))[0]
        if len(inside) == 0:
            return float("nan")
        k = int(inside[np.argmax(spec[inside])])
    if 1 <= k < len(spec) - 1:
        a, b, c = spec[k - 1], spec[k], spec[k + 1]
        k = k + 0.5 * (a - c) / (a - 2 * b + c + 1e-30)
    return float(k / (n * dt))




def upward_crossings(x: np.ndarray, dt: float, t0: float = 0.0, hysteresis: float = 0.3) -> np.ndarray:
    """Times [s] at which ``x`` (T,) crosses its median going up (linear interpolation),
    with a hysteresis h = ``hysteresis`` x std: a crossing counts only if ``x`` went below
    median - h since the previous one (chatter and small secondary bumps are not counted).
    Sample i is at ``t0 + i dt``."""
    x = np.asarray(x, np.float64)
    if len(x) < 3 or not np.all(np.isfinite(x)) or np.std(x) < 1e-9:
        return np.zeros(0)
    x = x - np.median(x)
    h = hysteresis * np.std(x)
    out, armed = [], False
    for i in range(1, len(x)):
        if x[i - 1] < -h:
            armed = True
        if armed and x[i - 1] < 0 <= x[i]:
            out.append(t0 + (i - 1 + x[i - 1] / (x[i - 1] - x[i])) * dt)
            armed = False
    return np.asarray(out)


def crossing_frequency(x: np.ndarray, dt: float, hysteresis: float = 0.3) -> float:
    """Mean frequency [Hz] from the upward median crossings of ``x``: (n - 1) cycles between
    the first and the last crossing; NaN with fewer than 3 crossings."""
    tc = upward_crossings(x, dt, hysteresis=hysteresis)
    return float((len(tc) - 1) / (tc[-1] - tc[0])) if len(tc) >= 3 else float("nan")


def constant_segments(t: np.ndarray, values: np.ndarray, *, min_len_s: float = 1.0,
                      max_segments: int = 12) -> list[tuple[float, float, float]]:
    """Runs of a recorded piecewise-constant signal (e.g. ``aux_sigma_s``) -> [(t0, t1, value)]
    with t0 of the first run 0 and t1 of the last the end of the record (t[-1]); [] when the
    signal is constant, not piecewise constant (more than ``max_segments`` runs, e.g. a
    linear schedule) or has a run shorter than ``min_len_s``."""
    t, v = np.asarray(t, np.float64), np.asarray(values, np.float64)
    if v.ndim != 1 or len(v) < 2 or not np.all(np.isfinite(v)):
        return []
    dt = t[1] - t[0]
    starts = np.concatenate([[0], np.nonzero(np.diff(v) != 0)[0] + 1])
    if len(starts) < 2 or len(starts) > max_segments:
        return []
    # sample i covers (t_i - dt, t_i]; the change happened at the start of the first new sample
    edges = [0.0] + [round(float(t[i] - dt), 6) for i in starts[1:]] + [float(t[-1])]
    segs = [(edges[k], edges[k + 1], float(v[i])) for k, i in enumerate(starts)]
    return segs if all(b - a >= min_len_s for a, b, _ in segs) else []


def segment_frequencies(t: np.ndarray, x: np.ndarray, segments, *, settle_s: float = 3.0,
                        method: str = "crossings", mask: np.ndarray | None = None) -> list[float]:
    """Frequency [Hz] of ``x`` (T,) in each segment (t0, t1, ...) after ``settle_s`` s of
    transient, by upward median crossings (``"crossings"``) or the FFT peak (``"fft"``,
    :func:`dominant_frequency`); samples outside ``mask`` (e.g. not alive) are dropped."""
    t, x = np.asarray(t, np.float64), np.asarray(x, np.float64)
    dt = float(t[1] - t[0])
    ok = np.ones(len(t), bool) if mask is None else np.asarray(mask, bool)
    out = []
    for seg in segments:
        t0, t1 = seg[0], seg[1]
        sel = (t > t0 + settle_s) & (t <= t1 + 1e-9) & ok
        xs = x[sel]
        if method == "crossings":
            out.append(crossing_frequency(xs, dt))
        elif method == "fft":
            out.append(dominant_frequency(xs, dt))
        else:
            raise ValueError(f"method {method!r} not in ('crossings', 'fft')")
    return out
