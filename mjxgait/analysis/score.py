"""Cross-correlation gait criterion (thesis §4.4), batched over a population.

For every candidate period P (``periods``, s) and time shift t0 = j P / n_shifts
(j = 0..n_shifts-1) a *pattern* is built by repeating the reference cycle:
``pattern(t) = ref(((t - t0) / P) mod 1)`` (periodic linear interpolation, :func:`mjxgait.analysis.reference.periodic_interp`), i.e. the
reference's phase 0 (right initial contact) falls at t0 + k P. Sample k of a simulated
signal is at ``t = t_start + k dt``; only samples with ``t >= t_start + skip_s`` (after the
start-up transient) enter the window.

Per signal, the pattern and the simulated window are made zero-mean and unit-norm and
their dot product r in [-1, 1] is taken (Pearson correlation, §4.4.1 "central point of the
cross-correlation of normalised vectors"); it is mapped to [0, 1] as ``(r + 1) / 2`` as in
the thesis (so an uncorrelated or constant signal scores 0.5, an inverted one 0). The
per-signal matrices are averaged with ``weights`` (normalised to sum 1) and, when
``alive`` is given, multiplied by the fraction of the window that is alive (samples after a
fall are excluded from the correlation and a fallen candidate cannot look perfect). The
maximum over the (period, shift) grid is the similarity; its position gives the period
and phase (= t0 in seconds, in [0, P)).

Cost: one batched matmul (batch, S, W) x (S, W, G) per chunk, G = n_periods * n_shifts
(three with ``alive``). The pattern bank (S, G, W) depends only on (reference, dt,
periods, n_shifts, n_samples, skip_s) and is built once per call, outside the batch map;
the batch is processed in chunks of ``chunk_size`` with ``lax.map`` to bound memory.
"""
from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from mjxgait.analysis.reference import Reference, periodic_interp
from mjxgait.core.batching import map_chunked

RefLike = Reference | ArrayLike     # a Reference or its mean cycle (S, n_ref)

_EPS = 1e-8


class XcorrResult(NamedTuple):
    """similarity (B,) in [0, 1]; period (B,) [s]; phase (B,) [s] in [0, period);
    matrix (B, n_periods, n_shifts) averaged mapped correlation; per_signal (B, S) mapped
    correlation (r + 1) / 2 of each signal at the best grid point (before the alive factor)."""

    similarity: jax.Array
    period: jax.Array
    phase: jax.Array
    matrix: jax.Array
    per_signal: jax.Array


def _as_array(reference: RefLike) -> jax.Array:
    """A ``Reference`` or array (S, n_ref) -> float32 (S, n_ref)."""
    if isinstance(reference, Reference):
        reference = reference.mean
    return jnp.asarray(reference, jnp.float32)


def _normalise(x: jax.Array, axis: int = -1) -> jax.Array:
    """Zero-mean, unit-norm along ``axis`` (same shape)."""
    x = x - jnp.mean(x, axis=axis, keepdims=True)
    return x / jnp.sqrt(jnp.sum(x * x, axis=axis, keepdims=True) + _EPS)


def window_start(dt: float, skip_s: float) -> int:
    """Index of the first sample used (static)."""
    return int(round(skip_s / dt))


def pattern_bank(reference: RefLike, dt: float, periods: ArrayLike, n_shifts: int, n_samples: int,
                 skip_s: float = 0.0, t_start: float = 0.0) -> jax.Array:
    """Zero-mean unit-norm patterns (S, n_periods * n_shifts, W), W = n_samples - k0
    (k0 = :func:`window_start`); reference (S, n_ref), periods (n_periods,) [s], dt [s].
    Grid index g = i_period * n_shifts + j_shift."""
    ref = _as_array(reference)
    periods = jnp.asarray(periods, jnp.float32)
    k0 = window_start(dt, skip_s)
    if n_samples - k0 < 2:
        raise ValueError(f"xcorr: window has {n_samples - k0} samples after skip_s={skip_s}")
    t = t_start + (k0 + jnp.arange(n_samples - k0, dtype=jnp.float32)) * dt          # (W,)
    frac = jnp.arange(n_shifts, dtype=jnp.float32) / n_shifts                          # (H,)
    ph = t[None, None, :] / periods[:, None, None] - frac[None, :, None]               # (P, H, W)
    pat = periodic_interp(ref, ph)                                                     # (S, P, H, W)
    return _normalise(pat.reshape(ref.shape[0], -1, t.shape[0]))


def _chunk_scores(sig: jax.Array, alive: jax.Array | None, bank: jax.Array, w: jax.Array,
                  penalize_fall: bool, bank2: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """sig (b, S, W), alive (b, W) float or None, bank (S, G, W) (and its square), w (S,) ->
    (matrix (b, G), per-signal mapped r (b, S, G))."""
    if alive is None:
        r = jnp.einsum("bsw,sgw->bsg", _normalise(sig), bank)
        cover = jnp.ones(sig.shape[:1], sig.dtype)
    else:
        m = alive
        msum = jnp.maximum(jnp.sum(m, -1), 1.0)                                        # (b,)
        mu = jnp.sum(sig * m[:, None], -1, keepdims=True) / msum[:, None, None]
        sc = (sig - mu) * m[:, None]
        ns = jnp.sqrt(jnp.sum(sc * sc, -1) + _EPS)                                     # (b, S)
        sp = jnp.einsum("bsw,sgw->bsg", sc, bank)
        mp = jnp.einsum("bw,sgw->bsg", m, bank)
        mp2 = jnp.einsum("bw,sgw->bsg", m, bank * bank if bank2 is None else bank2)
        npat = jnp.sqrt(jnp.maximum(mp2 - mp * mp / msum[:, None, None], 0.0) + _EPS)
        r = sp / (ns[..., None] * npat)
        cover = jnp.sum(m, -1) / m.shape[-1]
    mapped = 0.5 * (jnp.clip(r, -1.0, 1.0) + 1.0)
    mat = jnp.einsum("bsg,s->bg", mapped, w)
    if penalize_fall:
        mat = mat * cover[:, None]
    return mat, mapped


def _prepare(signals: ArrayLike, reference: RefLike, dt: float, periods: ArrayLike, n_shifts: int,
             skip_s: float, weights: ArrayLike | None, alive: ArrayLike | None, t_start: float
             ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array | None]:
    """-> (window (B, S, W), bank (S, G, W), weights (S,) summing to 1, alive (B, W) float or None)."""
    signals = jnp.asarray(signals, jnp.float32)
    ref = _as_array(reference)
    if signals.ndim != 3 or ref.ndim != 2 or signals.shape[1] != ref.shape[0]:
        raise ValueError(f"xcorr: signals {signals.shape} must be (batch, n_signals, n_samples) "
                         f"and reference {ref.shape} (n_signals, n_ref)")
    bank = pattern_bank(ref, dt, periods, n_shifts, signals.shape[-1], skip_s, t_start)
    k0 = window_start(dt, skip_s)
    w = jnp.ones(ref.shape[0], jnp.float32) if weights is None else jnp.asarray(weights, jnp.float32)
    w = w / jnp.sum(w)
    al = None if alive is None else jnp.asarray(alive, jnp.float32)[:, k0:]
    return signals[..., k0:], bank, w, al


@partial(jax.jit, static_argnames=("dt", "n_shifts", "skip_s", "t_start", "chunk_size", "penalize_fall"))
def _xcorr_full(signals: ArrayLike, ref: jax.Array, periods: jax.Array, weights: ArrayLike | None,
                alive: ArrayLike | None, *, dt: float, n_shifts: int, skip_s: float, t_start: float,
                chunk_size: int, penalize_fall: bool) -> XcorrResult:
    sig, bank, w, al = _prepare(signals, ref, dt, periods, n_shifts, skip_s, weights, alive, t_start)
    periods = jnp.asarray(periods, jnp.float32)
    bank2 = None if al is None else bank * bank       # hoisted out of the batch map

    def fn(s, a=None):
        mat, mapped = _chunk_scores(s, a, bank, w, penalize_fall, bank2)
        g = jnp.argmax(mat, -1)
        return mat, jnp.take_along_axis(mapped, g[:, None, None], -1)[..., 0]

    mat, per_sig = map_chunked(lambda a: fn(*a), (sig, al), chunk_size, batched=True)
    g = jnp.argmax(mat, -1)
    period = periods[g // n_shifts]
    phase = (g % n_shifts) / n_shifts * period
    return XcorrResult(jnp.max(mat, -1), period, phase,
                       mat.reshape(mat.shape[0], periods.shape[0], n_shifts), per_sig)


def xcorr_full(signals: ArrayLike, reference: RefLike, dt: float, periods: ArrayLike, n_shifts: int, *,
               skip_s: float = 0.0, weights: ArrayLike | None = None, alive: ArrayLike | None = None,
               t_start: float = 0.0, chunk_size: int = 256, penalize_fall: bool = True) -> XcorrResult:
    """Thesis §4.4 criterion with per-signal detail; see module doc.

    Args:
      signals: (B, S, N) simulated signals sampled every ``dt`` s (sample k at t_start + k dt)
      reference: (S, n_ref) one cycle on arange(n_ref)/n_ref, or a ``Reference``
      periods: (n_periods,) candidate periods [s]; n_shifts: shifts per period
      skip_s: start-up transient left out [s]; weights: (S,) signal weights (default equal)
      alive: (B, N) bool, samples after a fall are left out (and scale the result)
      chunk_size: batch chunk for ``lax.map`` (memory bound: chunk * S * G floats)
    """
    return _xcorr_full(signals, _as_array(reference), jnp.asarray(periods, jnp.float32),
                       weights, alive, dt=float(dt), n_shifts=int(n_shifts), skip_s=float(skip_s),
                       t_start=float(t_start), chunk_size=int(chunk_size),
                       penalize_fall=bool(penalize_fall))


def xcorr(signals: ArrayLike, reference: RefLike, dt: float, periods: ArrayLike, n_shifts: int,
          **kw: Any) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Public contract (SPEC "Score API"): returns ``(similarity, period, phase, matrix)``
    with shapes (B,), (B,), (B,), (B, n_periods, n_shifts). Keyword options as
    :func:`xcorr_full`."""
    return tuple(xcorr_full(signals, reference, dt, periods, n_shifts, **kw)[:4])


@partial(jax.jit, static_argnames=("dt", "n_shifts", "skip_s", "t_start", "chunk_size", "penalize_fall"))
def _xcorr_smooth(signals: ArrayLike, ref: jax.Array, periods: jax.Array, temperature: jax.Array,
                  weights: ArrayLike | None, alive: ArrayLike | None, *, dt: float, n_shifts: int,
                  skip_s: float, t_start: float, chunk_size: int, penalize_fall: bool
                  ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    sig, bank, w, al = _prepare(signals, ref, dt, periods, n_shifts, skip_s, weights, alive, t_start)
    periods = jnp.asarray(periods, jnp.float32)
    bank2 = None if al is None else bank * bank
    fn = lambda s, a=None: _chunk_scores(s, a, bank, w, penalize_fall, bank2)[0]  # noqa: E731
    mat = map_chunked(lambda a: fn(*a), (sig, al), chunk_size, batched=True)
    p = jax.nn.softmax(mat / temperature, axis=-1)                                      # (B, G)
    per_g = jnp.repeat(periods, n_shifts)
    ang = 2 * jnp.pi * jnp.tile(jnp.arange(n_shifts) / n_shifts, periods.shape[0])
    soft_period = p @ per_g
    soft_frac = jnp.mod(jnp.arctan2(p @ jnp.sin(ang), p @ jnp.cos(ang)) / (2 * jnp.pi), 1.0)
    return (jnp.sum(p * mat, -1), soft_period, soft_frac * soft_period,
            mat.reshape(mat.shape[0], periods.shape[0], n_shifts))


def xcorr_smooth(signals: ArrayLike, reference: RefLike, dt: float, periods: ArrayLike, n_shifts: int,
                 temperature: float = 0.01, *, skip_s: float = 0.0, weights: ArrayLike | None = None,
                 alive: ArrayLike | None = None, t_start: float = 0.0, chunk_size: int = 256,
                 penalize_fall: bool = True) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Differentiable variant: the max over the grid is replaced by the softmax-weighted
    mean ``sum_g softmax(M / temperature)_g M_g`` (stays in [0, 1], tends to the max as
    temperature -> 0); period and phase are softmax expectations (phase as a circular
    mean). Same shapes as :func:`xcorr`. Finite gradients w.r.t. ``signals`` (eps in the
    norms), also for constant signals."""
    return _xcorr_smooth(signals, _as_array(reference), jnp.asarray(periods, jnp.float32),
                         jnp.asarray(temperature, jnp.float32), weights, alive, dt=float(dt),
                         n_shifts=int(n_shifts), skip_s=float(skip_s), t_start=float(t_start),
                         chunk_size=int(chunk_size), penalize_fall=bool(penalize_fall))
