"""Differentiable gait measures for sensitivity maps (mjxgait issue 16, item 3).

The reported gait measures of :mod:`mjxgait.analysis.gait.measures` are built on events
(hysteresis thresholds, heel-strike sample indices): they are jittable, but piecewise
constant in the parameters, so their first-order derivative is 0 almost everywhere (a
stride period is an integer number of 10-ms samples). The measures here are smooth
surrogates of the same quantities, computed on a batched
:class:`~mjxgait.core.types.Trajectory` (batch B leading, T samples every ``dt`` s, sample
i at t = (i + 1) dt). They are what ``python -m mjxgait.sensitivity`` differentiates, with
forward mode (``jax.jvp``) or zeroth-order ES alike. Window: the alive samples with
t >= ``skip_s`` (:func:`mjxgait.analysis.gait.costs.sample_mask`), except the two
frequencies, which use every sample after ``skip_s`` (a fallen candidate's frozen signal
lowers its frequency).

================== ========= ==============================================================
measure            unit      surrogate (event-based counterpart in ``summary.json["gait"]``)
================== ========= ==============================================================
speed_m_s          m/s       mean forward pelvis velocity (``speed_m_s``: stride length /
                             stride period from heel strikes)
cadence_steps_min  steps/min 120 x the mean instantaneous frequency of the right hip angle
                             (one hip cycle per stride; ``cadence_steps_min``: 120 / period)
stride_length_m    m         speed / stride frequency (``stride_length_m``: pelvis x between
                             heel strikes)
stance_fraction    1         mean over both feet and the window of the soft loaded
                             indicator sigmoid((F - 0.05 BW) / 0.01 BW), F = heel + toe
                             vGRF (``stance_fraction``: hysteresis 0.05 / 0.02 BW)
foot_load_bw       BW        mean total vertical GRF of both feet (``foot_load_bw``, same
                             quantity over whole strides; :func:`objectives.foot_load`)
rms_<joint>_deg    deg       RMS error of the joint angle against the human reference cycle
                             laid at the smooth xcorr's period and phase
                             (:func:`objectives.pattern_rmse`; the centred, heel-strike-
                             aligned ``joints.<j>.rms_deg`` is event based)
xcorr              1         §4.4 similarity with the max over the (period, shift) grid
                             replaced by a softmax mean at temperature 0.02
                             (:func:`score.xcorr_smooth`, as the sweep's gradient refinement)
rhythm_hz          Hz        mean instantaneous frequency of the first CPG's rhythm
                             generator, right flexor minus extensor output (spinal networks
                             only; ``cpg_frequency_hz`` is its FFT peak)
================== ========= ==============================================================

Mean instantaneous frequency (:func:`phase_frequency`): the phase of the analytic signal
(Hilbert transform by FFT, Gabor 1946) is accumulated from the angles of consecutive
sample products, and its slope is fitted by Hann-weighted least squares over the window;
f = slope / 2 pi. Unlike zero-crossing counts it is differentiable everywhere, and the
Hann weights suppress the bias of a window that holds a fractional number of cycles.
On the single-joint CPG (10-s rollout) it reproduces the derivative of Eq. 5.1 to < 1 %.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from mjxgait.analysis import objectives
from mjxgait.analysis.gait import costs as gait_costs
from mjxgait.analysis.gait.ops import masked_mean
from mjxgait.analysis.reference import Reference
from mjxgait.core.types import JOINT_NAMES, Trajectory

LOAD_ON_BW = 0.05          # [BW] loaded threshold (the on-threshold of gait.events' hysteresis)
LOAD_WIDTH_BW = 0.01       # [BW] width of the soft loaded indicator
XCORR_TEMPERATURE = 0.02   # softmax temperature of the smooth xcorr (as the sweep's refinement)

#: name -> (unit, short description); the order of every measure vector
MEASURES: dict[str, tuple[str, str]] = {
    "speed_m_s": ("m/s", "mean forward pelvis velocity"),
    "cadence_steps_min": ("steps/min", "120 x right hip angle frequency"),
    "stride_length_m": ("m", "speed / stride frequency"),
    "stance_fraction": ("1", "soft share of time a foot is loaded (> 0.05 BW)"),
    "foot_load_bw": ("BW", "mean total vertical GRF of both feet"),
    **{f"rms_{j}_deg": ("deg", f"RMS error of {j} vs the reference cycle at the xcorr period/phase")
       for j in JOINT_NAMES},
    "xcorr": ("1", "smooth §4.4 cross-correlation similarity (softmax, T = 0.02)"),
    "rhythm_hz": ("Hz", "mean instantaneous frequency of the first CPG's RG (F - E)"),
}


def window_start(skip_s: float, dt: float) -> int:
    """First sample index i with t_i = (i + 1) dt >= skip_s (static)."""
    return max(0, int(np.ceil(skip_s / dt - 1.0 - 1e-6)))


def phase_frequency(x: ArrayLike, dt: float, skip_s: float = 0.0) -> jax.Array:
    """Mean instantaneous frequency [Hz] of ``x`` (..., T) sampled every ``dt`` s, over the
    samples with t >= ``skip_s`` (module doc). Differentiable; ~0 for a flat signal."""
    x = jnp.asarray(x, jnp.float32)[..., window_start(skip_s, dt):]
    n = x.shape[-1]
    if n < 8:
        raise ValueError(f"phase_frequency: {n} samples after skip_s = {skip_s} s (need >= 8)")
    x = x - jnp.mean(x, -1, keepdims=True)
    x = x / jnp.sqrt(jnp.mean(x * x, -1, keepdims=True) + 1e-12)       # unit RMS
    h = np.zeros(n, np.float32)                                          # analytic-signal filter
    h[0] = 1.0
    h[1:(n + 1) // 2] = 2.0
    if n % 2 == 0:
        h[n // 2] = 1.0
    z = jnp.fft.ifft(jnp.fft.fft(x, axis=-1) * h, axis=-1)
    w = z[..., 1:] * jnp.conj(z[..., :-1])
    dphi = jnp.arctan2(jnp.imag(w), jnp.real(w) + 1e-6)                 # (..., n-1) in (-pi, pi]
    phase = jnp.concatenate([jnp.zeros(dphi.shape[:-1] + (1,)), jnp.cumsum(dphi, -1)], -1)
    t = dt * np.arange(n, dtype=np.float32)
    hw = np.hanning(n + 2)[1:-1].astype(np.float32)                     # no zero end weights
    tm = np.sum(hw * t) / np.sum(hw)
    pm = jnp.sum(hw * phase, -1, keepdims=True) / np.sum(hw)
    slope = jnp.sum(hw * (t - tm) * (phase - pm), -1) / np.sum(hw * (t - tm) ** 2)
    return slope / (2.0 * np.pi)


def available_measures(has_rg: bool) -> tuple[str, ...]:
    """Measure names for a controller with (``has_rg``) or without a rhythm generator."""
    return tuple(m for m in MEASURES if has_rg or m != "rhythm_hz")


def smooth_measures(traj: Trajectory, aux: Mapping[str, jax.Array], reference: Reference, *, dt: float,
                    skip_s: float, signals: Sequence[str], periods: ArrayLike, n_shifts: int,
                    names: Sequence[str] | None = None,
                    temperature: float = XCORR_TEMPERATURE) -> jax.Array:
    """(B, M) smooth measures (module table) of a batched rollout, columns in ``names``
    order (default :data:`MEASURES` order, ``rhythm_hz`` only when ``aux`` has ``"rg"``).

    traj: batched Trajectory (B, T, ...); aux: the controller signals (``aux["rg"]`` (B, T,
    2 legs, n_cpg, 2 [F, E])); reference: :class:`~mjxgait.analysis.reference.Reference`
    holding ``signals`` (the xcorr signals; the joints must be among them); dt [s]; skip_s
    [s]; periods (n_periods,) [s] and n_shifts: the xcorr grid (config ``objective``)."""
    names = tuple(names) if names is not None else available_measures("rg" in aux)
    unknown = [n for n in names if n not in MEASURES]
    if unknown:
        raise ValueError(f"unknown measures {unknown}; known: {list(MEASURES)}")
    m = gait_costs.sample_mask(traj, skip_s, dt)                              # (B, T)
    out = {}
    out["speed_m_s"] = masked_mean(traj.pelvis_vel[..., 0], m)
    f_stride = phase_frequency(traj.joint_angle[..., JOINT_NAMES.index("hip_r")], dt, skip_s)
    out["cadence_steps_min"] = 120.0 * f_stride
    out["stride_length_m"] = out["speed_m_s"] / jnp.maximum(f_stride, 1e-3)
    F = traj.grf_heel + traj.grf_toe                                          # (B, T, 2)
    loaded = jax.nn.sigmoid((F - LOAD_ON_BW) / LOAD_WIDTH_BW)
    out["stance_fraction"] = masked_mean(jnp.mean(loaded, -1), m)
    out["foot_load_bw"] = masked_mean(jnp.sum(F, -1), m)
    if any(n.startswith("rms_") or n == "xcorr" for n in names):
        sim, period, phase, _ = objectives.xcorr_terms(
            traj, reference, signals=tuple(signals), periods=tuple(float(p) for p in periods),
            n_shifts=int(n_shifts), skip_s=skip_s, dt=dt, smooth_temperature=temperature)
        out["xcorr"] = sim
        for j in JOINT_NAMES:
            if f"rms_{j}_deg" in names:
                out[f"rms_{j}_deg"] = np.rad2deg(1.0) * objectives.pattern_rmse(
                    traj, reference, [j], period, phase, dt=dt, skip_s=skip_s)
    if "rhythm_hz" in names:
        if "rg" not in aux:
            raise ValueError("rhythm_hz needs a controller with a rhythm generator (aux['rg'])")
        rg = aux["rg"][..., 0, 0, :]                                          # (B, T, 2) right leg, CPG 0
        out["rhythm_hz"] = phase_frequency(rg[..., 0] - rg[..., 1], dt, skip_s)
    return jnp.stack([out[n] for n in names], -1)
