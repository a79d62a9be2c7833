"""Gait measures that chatter cannot fool (mjxgait issue 12): jittable, vmappable.

:func:`gait_measures` takes batched ``Trajectory`` arrays (batch leading, then time T):
``grf_heel``/``grf_toe`` (B, T, 2) [BW, right, left], ``joint_angle`` (B, T, 6) [rad,
OpenSim signs], ``trunk_angle`` (B, T) [rad], ``pelvis_pos`` (B, T, 2) [m], ``alive``
(B, T) and the human reference cycle ``ref`` (4, n_ref) = right hip, knee, ankle [rad] and
vertical GRF [BW] with phase 0 = right initial contact (``reference_curves``). Fixed shapes
(at most ``max_events`` heel strikes per foot), no Python control flow on data.

Events per foot come from :mod:`mjxgait.analysis.gait.events` (hysteresis 0.05/0.02 BW, heel
strike = loaded onset after >= 0.2 s unloaded). A stride of a foot = consecutive heel
strikes of that foot, both at t >= ``skip_s`` and alive. Windows: each foot's measures
use the span of its complete strides; two-foot measures (double support, flight, foot
load, trunk) use the right foot's span (the left's if the right has no stride).

Conventions:
- vGRF peaks: the per-foot vGRF of every stance is time-normalised from heel strike (0 %)
  to toe-off (100 %), 51 points, and averaged; first peak = max over 0-50 %, second peak =
  max over 50-100 %, mid-stance trough = min over 30-70 % of stance (the weight-acceptance
  / mid-stance / push-off extrema F1, F2, F3 of Winter 1991, *The Biomechanics and Motor
  Control of Human Gait*, and Perry & Burnfield 2010, *Gait Analysis*, ch. 19).
- Harness load: over whole cycles of periodic level walking the body's mean vertical
  acceleration is zero, so the mean total vertical support equals body weight (1 BW);
  what the feet do not carry, the harness (or anything else) does: 1 - mean foot load.
- Knee loading-response flexion: ABSOLUTE peak flexion (deg, -knee angle) of the mean
  cycle within the first 15 % of the gait cycle after heel strike (``knee_lr_flexion_deg``);
  the rise above the flexion at heel strike is ``knee_lr_flexion_rel_deg``. Human:
  Falisse 2019 subject 1 (shipped reference) 27.6 deg absolute, 15.3 deg relative.
- Knee on its extension limit: angle > -5 deg - 1 deg (H0918 knee range -120..-5 deg).
- Joint curves: every stride of a foot is time-normalised between its heel strikes onto
  arange(n_ref)/n_ref and averaged, then compared with the reference aligned at heel
  strike (no best shift): Pearson r and centred RMS (RMS after removing each curve's
  mean; deg for joints, BW for the vGRF). Left strides are compared with the right
  reference curves (the reference is symmetrised: left(phi) = right(phi - 0.5)).
- Step asymmetry: |1 - 2 f|, f = phase of the first left heel strike inside a right stride
  (right heel strike to the next), averaged over the right strides; 0 = symmetric.
"""
from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from mjxgait.analysis.gait.events import cycle_sample, foot_events, hysteresis, raw_onsets
from mjxgait.analysis.gait.ops import mean_where
from mjxgait.analysis.reference import Reference
from mjxgait.core.types import Trajectory

G = 9.81
REF_SIGNALS = ("hip_r", "knee_r", "ankle_r", "grf.vertical_r")
KNEE_LIMIT_RAD = float(np.deg2rad(-5.0))
N_STANCE = 51


class GaitMeasures(NamedTuple):
    """One candidate (a batch adds a leading B). Per foot axes are [right, left]; NaN
    where there is no complete stride. Units in the names; fractions in [0, 1].

    period_s, cadence_steps_min, stride_length_m, speed_m_s, froude: scalars (pooled over
    both feet's strides; Froude = v^2 / (g L), NaN without a leg length), step_asymmetry
    (scalar, module doc); n_strides (2,) int; stance_fraction,
    loaded_fraction (hysteresis only), heel_loading, toe_loading (share of stance with
    heel / toe loaded), onsets_per_stride (raw contact onsets per stride), grf_max_bw (mean
    per-stance maximum vGRF), knee_limit_stance (share of stance on the knee extension
    limit), knee_lr_flexion_deg, knee_lr_flexion_rel_deg, ankle_pf_peak_deg,
    ankle_pf_phase_pct: (2,); double_support, flight_fraction, foot_load_bw,
    harness_load_bw, trunk_lean_mean_deg, trunk_lean_range_deg, trunk_lean_min_deg,
    trunk_lean_max_deg: scalars; grf_peaks_bw
    (2, 3) [first peak, trough, second peak]; grf_stance (2, 51) mean stance vGRF; cycle
    (2, 4, n_ref) mean cycles [hip, knee, ankle (rad), vGRF]; corr, crms (2, 4) vs ``ref``
    (crms in deg for joints, BW for vGRF); hs, to (2, K) sample indices (T = none).
    """

    period_s: jax.Array
    cadence_steps_min: jax.Array
    stride_length_m: jax.Array
    speed_m_s: jax.Array
    froude: jax.Array
    step_asymmetry: jax.Array
    n_strides: jax.Array
    stance_fraction: jax.Array
    loaded_fraction: jax.Array
    heel_loading: jax.Array
    toe_loading: jax.Array
    onsets_per_stride: jax.Array
    grf_max_bw: jax.Array
    knee_limit_stance: jax.Array
    knee_lr_flexion_deg: jax.Array
    knee_lr_flexion_rel_deg: jax.Array
    ankle_pf_peak_deg: jax.Array
    ankle_pf_phase_pct: jax.Array
    double_support: jax.Array
    flight_fraction: jax.Array
    foot_load_bw: jax.Array
    harness_load_bw: jax.Array
    trunk_lean_mean_deg: jax.Array
    trunk_lean_range_deg: jax.Array
    trunk_lean_min_deg: jax.Array
    trunk_lean_max_deg: jax.Array
    grf_peaks_bw: jax.Array
    grf_stance: jax.Array
    cycle: jax.Array
    corr: jax.Array
    crms: jax.Array
    hs: jax.Array
    to: jax.Array


def _frac(c: jax.Array, w: jax.Array) -> jax.Array:
    """Fraction of the window w (bool) where c holds; NaN for an empty window."""
    return mean_where(c.astype(jnp.float32), w)


def _pearson_crms(x: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """x, y (..., n) -> (Pearson r, centred RMS) along the last axis."""
    xc, yc = x - x.mean(-1, keepdims=True), y - y.mean(-1, keepdims=True)
    r = jnp.sum(xc * yc, -1) / jnp.sqrt(jnp.sum(xc ** 2, -1) * jnp.sum(yc ** 2, -1) + 1e-30)
    return r, jnp.sqrt(jnp.mean((xc - yc) ** 2, -1))


def _one(heel: jax.Array, toe: jax.Array, q: jax.Array, trunk: jax.Array, px: jax.Array, alive: jax.Array,
         ref: jax.Array, *, dt: float, t_start: float, skip_s: float, leg_length: float | None, k: int,
         raw_threshold: float, ev_kw: dict[str, float]) -> GaitMeasures:
    """One candidate: heel/toe (T, 2) [BW], q (T, 6) [rad], trunk (T,) [rad], px (T, 2) [m],
    alive (T,), ref (4, n_ref) -> its GaitMeasures (no batch axis)."""
    T = heel.shape[0]
    alive = jnp.cumsum(~jnp.asarray(alive, bool)) == 0               # alive so far
    f = heel + toe                                                    # (T, 2)
    ev = jax.vmap(lambda x: foot_events(x, alive, dt, k, **ev_kw))(f.T)   # leaves (2, ...)
    hs, to, st, ld = ev["hs"], ev["to"], ev["stance"], ev["loaded"]
    on, off = ev_kw.get("on", 0.05), ev_kw.get("off", 0.02)
    t_hs = t_start + dt * hs
    ok = (hs[:, :-1] < T) & (hs[:, 1:] < T) & (t_hs[:, :-1] >= skip_s - 1e-6)   # (2, K-1)
    i0, i1 = hs[:, :-1], hs[:, 1:]
    # sub-sample heel strike: linear crossing of the on-threshold before sample hs
    hc = jnp.clip(hs, 1, T - 1)
    fa, fb = jnp.take_along_axis(f.T, hc - 1, -1), jnp.take_along_axis(f.T, hc, -1)
    hs_f = hc - 1 + jnp.clip((on - fa) / jnp.where(fb > fa, fb - fa, 1.0), 0.0, 1.0)
    j0, j1 = hs_f[:, :-1], hs_f[:, 1:]
    n_str = jnp.sum(ok, -1)
    dur = (i1 - i0) * dt
    period = mean_where(dur, ok, axis=(0, 1))
    length = jnp.take(px[:, 0], jnp.clip(i1, 0, T - 1)) - jnp.take(px[:, 0], jnp.clip(i0, 0, T - 1))
    slen = mean_where(length, ok, axis=(0, 1))
    speed = slen / period
    # step asymmetry: phase of the first left heel strike inside each right stride
    hl = hs_f[1]                                                      # (K,) fractional
    inside = (hs[1][None, :] >= i0[0][:, None]) & (hs[1][None, :] < i1[0][:, None])   # (K-1, K)
    first_l = jnp.min(jnp.where(inside, hl[None, :], jnp.inf), -1)
    f_l = (first_l - j0[0]) / jnp.maximum(j1[0] - j0[0], 1e-6)
    step_asym = mean_where(jnp.abs(1.0 - 2.0 * f_l), ok[0] & jnp.isfinite(first_l))
    idx = jnp.arange(T)
    a = jnp.min(jnp.where(ok, i0, T), -1)
    b = jnp.max(jnp.where(ok, i1, 0), -1)
    win = (idx[None] >= a[:, None]) & (idx[None] < b[:, None])        # (2, T) per-foot span
    W = jnp.where(n_str[0] > 0, win[0], win[1])                      # two-foot span
    stw = st & win
    heel_ld = jax.vmap(lambda x: hysteresis(x, on, off))(heel.T)
    toe_ld = jax.vmap(lambda x: hysteresis(x, on, off))(toe.T)
    onsets = jnp.sum(jax.vmap(lambda x: raw_onsets(x, raw_threshold))(f.T) & win, -1)
    # per-stance maximum vGRF via a stride id per sample
    sid = jax.vmap(lambda h: jnp.searchsorted(h, idx, side="right") - 1)(hs)     # (2, T)
    sok = jnp.take_along_axis(jnp.pad(ok, ((0, 0), (0, 1))), jnp.clip(sid, 0, k - 1), -1) & (sid >= 0)
    fmax = jax.vmap(lambda x, s, m: jax.ops.segment_max(jnp.where(m, x, -jnp.inf), jnp.where(m, s, k),
                                                         num_segments=k + 1)[:k - 1])(f.T, sid, st & sok)
    fmax_ok = ok & jnp.isfinite(fmax)
    # stance curves (heel strike -> last stance sample) and gait cycles (HS -> next HS)
    sig = jnp.stack([jnp.concatenate([q[:, 3 * s:3 * s + 3], f[:, s:s + 1]], -1) for s in (0, 1)])  # (2, T, 4)
    st_ok = ok & (to[:, :-1] < i1)
    stc = jax.vmap(jax.vmap(lambda x, u, v: cycle_sample(x, u, v, N_STANCE, True), (None, 0, 0)))(
        f.T, j0, (to[:, :-1] - 1).astype(jnp.float32))         # (2, K-1, 51)
    grf_st = mean_where(stc, st_ok[..., None], axis=1)                                  # (2, 51)
    n_ref = ref.shape[-1]
    cyc = jax.vmap(jax.vmap(lambda x, u, v: cycle_sample(x, u, v, n_ref), (None, 0, 0)))(
        sig, j0, j1)                       # (2, K-1, n, 4)
    cycle = jnp.swapaxes(mean_where(cyc, ok[..., None, None], axis=1), -1, -2)           # (2, 4, n)
    u = jnp.linspace(0.0, 1.0, N_STANCE)
    pk1 = jnp.max(jnp.where(u <= 0.5, grf_st, -jnp.inf), -1)
    pk2 = jnp.max(jnp.where(u >= 0.5, grf_st, -jnp.inf), -1)
    tr = jnp.min(jnp.where((u >= 0.3) & (u <= 0.7), grf_st, jnp.inf), -1)
    deg = 180.0 / jnp.pi
    flex = -cycle[:, 1] * deg
    lr = jnp.arange(n_ref) <= int(round(0.15 * n_ref))
    knee_lr = jnp.max(jnp.where(lr, flex, -jnp.inf), -1)
    pf = -cycle[:, 2] * deg
    scale = jnp.array([deg, deg, deg, 1.0])
    r, crms = _pearson_crms(cycle * scale[:, None], jnp.asarray(ref)[None] * scale[:, None])
    knee_lim = q[:, jnp.array([1, 4])].T > KNEE_LIMIT_RAD - np.deg2rad(1.0)          # (2, T)
    lean = trunk * deg
    fl = mean_where(f.sum(-1), W)
    anyw = jnp.any(W)
    lmax = jnp.where(anyw, jnp.max(jnp.where(W, lean, -jnp.inf)), jnp.nan)
    lmin = jnp.where(anyw, jnp.min(jnp.where(W, lean, jnp.inf)), jnp.nan)
    nan_if = lambda v, m: jnp.where(m, v, jnp.nan)  # noqa: E731
    has = n_str > 0
    return GaitMeasures(
        period_s=period, cadence_steps_min=120.0 / period, stride_length_m=slen, speed_m_s=speed,
        froude=speed ** 2 / (G * leg_length) if leg_length else jnp.full_like(speed, jnp.nan),
        step_asymmetry=step_asym, n_strides=n_str,
        stance_fraction=_frac(st, win), loaded_fraction=_frac(ld, win),
        heel_loading=_frac(heel_ld, stw),
        toe_loading=_frac(toe_ld, stw),
        onsets_per_stride=nan_if(onsets / jnp.maximum(n_str, 1), has),
        grf_max_bw=mean_where(fmax, fmax_ok), knee_limit_stance=_frac(knee_lim, stw),
        knee_lr_flexion_deg=knee_lr, knee_lr_flexion_rel_deg=knee_lr - flex[:, 0],
        ankle_pf_peak_deg=jnp.max(pf, -1),
        ankle_pf_phase_pct=nan_if(100.0 * jnp.argmax(pf, -1) / n_ref, has),
        double_support=_frac(st[0] & st[1], W), flight_fraction=_frac(~ld[0] & ~ld[1], W),
        foot_load_bw=fl, harness_load_bw=1.0 - fl,
        trunk_lean_mean_deg=mean_where(lean, W),
        trunk_lean_range_deg=lmax - lmin, trunk_lean_min_deg=lmin, trunk_lean_max_deg=lmax,
        grf_peaks_bw=jnp.stack([pk1, tr, pk2], -1), grf_stance=grf_st, cycle=cycle,
        corr=r, crms=crms, hs=hs, to=to)


@partial(jax.jit, static_argnames=("dt", "t_start", "skip_s", "leg_length", "max_events",
                                   "raw_threshold", "on", "off", "bounce_s", "min_load_s",
                                   "min_swing_s"))
def gait_measures(grf_heel: jax.Array, grf_toe: jax.Array, joint_angle: jax.Array, trunk_angle: jax.Array,
                  pelvis_pos: jax.Array, alive: jax.Array, ref: jax.Array, *,
                  dt: float, t_start: float, skip_s: float = 0.0, leg_length: float | None = None,
                  max_events: int = 48, raw_threshold: float = 1e-3, on: float = 0.05,
                  off: float = 0.02, bounce_s: float = 0.05, min_load_s: float = 0.06,
                  min_swing_s: float = 0.2) -> GaitMeasures:
    """Batched measures (module doc); every argument but ``ref`` has the batch leading.
    Sample i is at ``t_start + i dt`` [s]; ``on``/``off`` [BW] hysteresis thresholds;
    ``bounce_s``, ``min_load_s``, ``min_swing_s`` [s] (:mod:`mjxgait.analysis.gait.events`);
    ``leg_length`` [m] of the model for the Froude number (None: NaN); ``max_events`` heel
    strikes kept per foot."""
    kw = dict(dt=float(dt), t_start=float(t_start), skip_s=float(skip_s),
              leg_length=None if leg_length is None else float(leg_length),
              k=int(max_events), raw_threshold=float(raw_threshold),
              ev_kw=dict(on=on, off=off, bounce_s=bounce_s, min_load_s=min_load_s, min_swing_s=min_swing_s))
    return jax.vmap(lambda *a: _one(*a, ref, **kw))(grf_heel, grf_toe, joint_angle, trunk_angle,
                                                    pelvis_pos, alive)


def reference_curves(ref: Reference) -> np.ndarray:
    """``Reference`` -> (4, n_ref) right hip, knee, ankle [rad], vGRF [BW] (phase 0 = IC)."""
    return np.asarray(ref.select(REF_SIGNALS).mean, np.float32)


def measures_from_trajectory(traj: Trajectory, ref: Reference | ArrayLike, *,
                             dt: float | None = None, t_start: float | None = None,
                             **kw: Any) -> GaitMeasures:
    """:func:`gait_measures` on a batched ``Trajectory``; ``ref`` a ``Reference`` or
    (4, n_ref) array (:func:`reference_curves`). dt / t_start from ``traj.t``."""
    curves = ref if isinstance(ref, (np.ndarray, jax.Array)) else reference_curves(ref)
    t = np.asarray(traj.t)
    t = t if t.ndim == 1 else t[0]
    dt = float(round(float(t[1] - t[0]), 9)) if dt is None else float(dt)
    t_start = float(t[0]) if t_start is None else float(t_start)
    return gait_measures(traj.grf_heel, traj.grf_toe, traj.joint_angle, traj.trunk_angle,
                         traj.pelvis_pos, traj.alive, jnp.asarray(curves), dt=dt, t_start=t_start, **kw)
