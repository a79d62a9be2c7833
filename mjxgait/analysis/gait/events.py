"""Robust per-foot contact events that contact chatter cannot fool (mjxgait issue 12): the
one gait-event system of every reported measure and every event-based objective term.

Works on ONE candidate, time leading: forces (T,) or (T, 2) [body weights], fixed shapes,
no Python control flow on data; ``mjxgait.analysis.gait.measures`` vmaps it over feet and the batch.

Pipeline for one foot (vertical force F = heel + toe, sample i at ``t_start + i dt``):

1. ``loaded``: Schmitt trigger on F: becomes True when F > ``on`` (0.05 BW), False again
   only when F < ``off`` (0.02 BW) (:func:`hysteresis`, a ``lax.scan``).
2. bounce merge: unloaded gaps shorter than ``bounce_s`` (0.05 s) inside a loading are
   filled, so a touch - short lift - stance sequence starts the stance at the first touch.
3. tap removal: loaded runs shorter than ``min_load_s`` (0.06 s) are dropped (a 20-ms tap
   in swing carries no weight worth a stance; human stance lasts ~0.6 s).
4. swing rule: unloaded gaps shorter than ``min_swing_s`` (0.2 s) are filled: a heel
   strike is a loaded onset after >= 0.2 s unloaded, anything earlier is the same stance.

``stance`` is the result; heel strike (HS) = its rising edge, toe-off (TO) = its falling
edge. Runs touching the start or end of the record are never altered (their length is
unknown); an HS is only valid with >= ``min_swing_s`` of observed swing before it.
Raw onsets (no hysteresis, F > ``raw_threshold`` = 1e-3 BW) count every touch (chatter).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from mjxgait.analysis.gait.ops import fall, fill_short, first_k, rise


def hysteresis(f: ArrayLike, on: float, off: float) -> jax.Array:
    """Schmitt trigger along time: f (T,) -> loaded (T,) bool; starts unloaded unless
    f[0] > on; turns on when f > on, off when f < off (off <= on)."""
    def step(s, x):
        s = jnp.where(s, x >= off, x > on)
        return s, s
    return jax.lax.scan(step, jnp.asarray(False), f)[1]


def stance_mask(f: jax.Array, dt: float, *, on: float = 0.05, off: float = 0.02,
                bounce_s: float = 0.05, min_load_s: float = 0.06,
                min_swing_s: float = 0.2) -> tuple[jax.Array, jax.Array]:
    """One foot's force f (T,) [BW] -> (loaded (T,), stance (T,)) bool (module doc)."""
    n = lambda s: int(round(s / dt))  # noqa: E731 - durations in samples (static)
    loaded = hysteresis(f, on, off)
    st = fill_short(loaded, n(bounce_s), False)
    st = fill_short(st, n(min_load_s), True)
    st = fill_short(st, n(min_swing_s), False)
    return loaded, st


def foot_events(f: jax.Array, alive: jax.Array, dt: float, k: int, *, min_swing_s: float = 0.2,
                **kw: float) -> dict[str, jax.Array]:
    """One foot: f (T,) [BW], alive (T,) bool -> dict of (T,) masks ``loaded``, ``stance``
    and (k,) int32 sample indices ``hs`` / ``to`` (T where absent) of heel strikes and
    toe-offs; ``hs`` only where the foot was seen unloaded >= min_swing_s before and the
    body is alive; ``to[j]`` is the first toe-off after ``hs[j]`` (T if none)."""
    T = f.shape[0]
    loaded, st = stance_mask(f, dt, min_swing_s=min_swing_s, **kw)
    n_sw = min(int(round(min_swing_s / dt)), T)          # a run shorter than a swing has no onset
    # observed swing before the onset: the sample n_sw before must be unloaded too
    prev_unl = jnp.concatenate([jnp.zeros((n_sw,), bool), ~st[:T - n_sw]]) if n_sw > 0 else jnp.ones((T,), bool)
    hs_mask = rise(st) & prev_unl & alive
    to_mask = fall(st) & alive
    hs = first_k(hs_mask, k)
    to_all = first_k(to_mask, k + 1)
    # first toe-off strictly after each heel strike
    j = jnp.searchsorted(to_all, hs, side="right")
    to = jnp.where(hs < T, to_all[jnp.clip(j, 0, k)], T)
    return dict(loaded=loaded, stance=st, hs=hs, to=to)


def raw_onsets(f: jax.Array, threshold: float = 1e-3) -> jax.Array:
    """Every contact onset without hysteresis: f (T,) -> (T,) bool rising edges of f > threshold."""
    return rise(f > threshold)


def cycle_sample(x: jax.Array, i0: ArrayLike, i1: ArrayLike, n: int, closed: bool = False) -> jax.Array:
    """Time-normalise x (T, ...) between fractional sample indices i0 -> i1 (scalars) onto
    n points: phases arange(n)/n (periodic cycle, ``closed`` False, e.g. heel strike to
    the next heel strike) or linspace(0, 1, n) (``closed`` True, e.g. a stance from heel
    strike to toe-off). Linear interpolation, indices clipped to the record -> (n, ...)."""
    T = x.shape[0]
    u = jnp.linspace(0.0, 1.0, n) if closed else jnp.arange(n) / n
    pos = jnp.clip(i0 + u * (i1 - i0), 0.0, T - 1.0)
    lo = jnp.floor(pos).astype(jnp.int32)
    hi = jnp.minimum(lo + 1, T - 1)
    w = (pos - lo).reshape((n,) + (1,) * (x.ndim - 1))
    return (1 - w) * x[lo] + w * x[hi]
