"""Objectives of thesis §4.3.2 and their weighted composite, on batched ``Trajectory``.

SIGN CONVENTION: every *fitness* returned here is "higher is better" (the optimiser
maximises it). Individual terms keep their natural units and sign (distance in m, work in
J, similarity in [0, 1]); the thesis's own ``optimval = -100 D + W`` is lower-is-better
and is returned as such by :func:`optimval`; the term ``"optimval"`` in :func:`evaluate`
is its negation ``100 D - W`` so that it, too, is higher-is-better.

Terms of :func:`evaluate` (each (B,)):

============== ====================================================================
xcorr          §4.4 similarity in [0, 1] (``mjxgait.analysis.score``) vs the human reference
distance       pelvis x travelled until the fall (last alive sample) [m]      (§4.3.2.1)
speed          distance / whole simulated duration [m/s] (falls lower it)
work           positive muscle work sum_t sum_m max(0, P) dt while alive [J] (§4.3.2.2)
optimval       100 D - W  (= -thesis optimval)
alive          fraction of samples alive [0, 1]
speed_target   -|speed - target_speed| [m/s] (0 = on target)
period_target  -|xcorr period - target_period| [s]
joint_rmse     -RMS error [rad] of the joint angles against the reference cycle laid at the
               xcorr's best period and phase (alive samples after skip_s): the amplitude
               and offset that the normalised §4.4 criterion ignores (our addition)
grf_rmse       -RMS error [BW] of the vertical GRF (heel + toe, both feet) against the
               reference cycle at the same period and phase: penalises a body carried by
               the harness (unloaded feet) and impact spikes (our addition; needs GRF in
               the cross-correlation signals, ``objective.signals = "joints+grf"``)
foot_load      -|mean total vertical GRF [BW] over alive samples after skip_s - target|:
               target 0.8 with the default harness (it carries ~20 % of body weight at
               the standing pose), 1.0 without (``target_foot_load``; our addition)
speed_band, effort, grf_excess, limit, trunk, cot
               physiological costs of :mod:`mjxgait.analysis.gait_costs` (after SCONE's gait
               measures; ``limit`` needs ``joint_range``; ``cot`` = -gross metabolic cost
               of transport [J/kg/m], Bhargava 2004, :mod:`mjxgait.body.metabolics`)
============== ====================================================================

Weights are a dict ``{term: weight}``, e.g. ``{"xcorr": 1.0, "distance": 0.1,
"work": -1e-4}``; ``fitness = sum_k w_k term_k``. A candidate whose fitness is not finite
(NaN blow-up) gets ``fail_fitness`` so it never poisons the optimiser.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.analysis import gait
from mjxgait.analysis import gait_costs
from mjxgait.analysis import score
from mjxgait.analysis.reference import periodic_interp
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES

TERMS = ("xcorr", "distance", "speed", "work", "optimval", "alive", "speed_target", "period_target",
         "joint_rmse", "grf_rmse", "foot_load", *gait_costs.COST_TERMS,
         *gait_costs.EVENT_TERMS)
GRF_NAMES = ("grf.vertical_r", "grf.vertical_l")
TARGET_FOOT_LOAD = 0.8   # [BW] mean over a gait cycle with the default harness pre-stretch
DEFAULT_XCORR_SIGNALS: tuple[str, ...] = (*JOINT_NAMES, *(f"emg.{m}" for m in MUSCLE_NAMES))
DEFAULT_PERIODS = tuple(np.linspace(0.8, 2.0, 25).round(4))  # Pachi & Li: 0.8..2 s (§4.3.2.2)


def _dt(traj, dt):
    if dt is not None:
        return float(dt)
    t = traj.t if traj.t.ndim == 1 else traj.t[0]
    return float(t[1] - t[0])


def trajectory_signals(traj, names, emg_source: str = "activation") -> jnp.ndarray:
    """Stack named signals of a batched Trajectory -> (B, S, T). Names: JOINT_NAMES
    ("hip_r", ...) [rad]; "emg.<muscle>" -> ``traj.activation`` (or ``excitation``);
    "grf.vertical_r"/"_l" -> heel + toe [BW]; "trunk" -> trunk_angle [rad]."""
    if emg_source not in ("activation", "excitation"):
        raise ValueError(f"emg_source must be 'activation' or 'excitation', got {emg_source!r}")
    emg = getattr(traj, emg_source)
    out = []
    for n in names:
        if n in JOINT_NAMES:
            out.append(traj.joint_angle[..., JOINT_NAMES.index(n)])
        elif n.startswith("emg.") and n[4:] in MUSCLE_NAMES:
            out.append(emg[..., MUSCLE_NAMES.index(n[4:])])
        elif n in ("grf.vertical_r", "grf.vertical_l"):
            s = 0 if n.endswith("_r") else 1
            out.append(traj.grf_heel[..., s] + traj.grf_toe[..., s])
        elif n == "trunk":
            out.append(traj.trunk_angle)
        else:
            raise ValueError(f"unknown signal name {n!r}")
    return jnp.stack(out, axis=-2)


def distance_walked(traj) -> jnp.ndarray:
    """(B,) pelvis x from the first to the last alive sample [m] (§4.3.2.1)."""
    return gait.distance_before_fall(traj.pelvis_pos[..., 0], traj.alive)[0]


def mean_speed(traj, dt: float | None = None) -> jnp.ndarray:
    """(B,) distance walked / whole duration T dt [m/s]."""
    return distance_walked(traj) / (traj.alive.shape[-1] * _dt(traj, dt))


def positive_work(traj, dt: float | None = None) -> jnp.ndarray:
    """(B,) W = sum_t sum_m max(0, P_m(t)) dt over alive samples [J] (§4.3.2.2)."""
    p = jnp.where(jnp.isfinite(traj.muscle_power), traj.muscle_power, 0.0)
    pos = jnp.sum(jnp.maximum(p, 0.0), -1) * traj.alive
    return jnp.sum(pos, -1) * _dt(traj, dt)


def optimval(traj, dt: float | None = None) -> jnp.ndarray:
    """(B,) the thesis's optimval = -100 D + W (LOWER is better, §4.3.2.2)."""
    return -100.0 * distance_walked(traj) + positive_work(traj, dt)


def xcorr_terms(traj, reference=None, *, signals=DEFAULT_XCORR_SIGNALS, periods=DEFAULT_PERIODS,
                n_shifts: int = 50, skip_s: float = 2.0, weights=None, emg_source="activation",
                dt: float | None = None, smooth_temperature: float | None = None,
                chunk_size: int = 256):
    """§4.4 criterion of a Trajectory against ``reference`` (default: the shipped one,
    restricted to ``signals``) -> XcorrResult (hard max) or the smooth tuple when
    ``smooth_temperature`` is given. Time of sample 0 is taken from the Trajectory
    convention (t = dt), alive samples only."""
    from mjxgait.analysis.reference import Reference, load_default_reference
    dt = _dt(traj, dt)
    if reference is None:
        reference = load_default_reference(list(signals))
    elif isinstance(reference, Reference):
        reference = reference.select(list(signals))
    sig = trajectory_signals(traj, signals, emg_source)
    kw = dict(skip_s=skip_s, weights=weights, alive=traj.alive, t_start=dt, chunk_size=chunk_size)
    if smooth_temperature is not None:
        return score.xcorr_smooth(sig, reference, dt, jnp.asarray(periods), n_shifts,
                                  smooth_temperature, **kw)
    return score.xcorr_full(sig, reference, dt, jnp.asarray(periods), n_shifts, **kw)


def pattern_rmse(traj, reference, names, period, phase, *, dt: float, skip_s: float = 0.0):
    """(B,) RMS difference [signal units] between the named signals and the reference cycle
    placed at each candidate's ``period`` (B,) [s] and ``phase`` (B,) [s] (the xcorr
    convention: reference phase 0 at t = phase), over alive samples with t >= skip_s."""
    from mjxgait.analysis.reference import Reference
    ref = reference.select(list(names)).mean if isinstance(reference, Reference) else reference
    ref = jnp.asarray(ref, jnp.float32)
    sig = trajectory_signals(traj, names)                                   # (B, S, T)
    t = dt * (1 + jnp.arange(sig.shape[-1], dtype=jnp.float32))
    period = jnp.maximum(jnp.asarray(period, jnp.float32), 1e-3)
    ph = (t[None, :] - jnp.asarray(phase, jnp.float32)[:, None]) / period[:, None]     # (B, T)
    pat = jax.vmap(lambda p: periodic_interp(ref, p))(ph)                   # (B, S, T)
    m = gait_costs.sample_mask(traj, skip_s, dt)                            # (B, T)
    err2 = jnp.mean((sig - pat) ** 2, axis=1)
    return jnp.sqrt(jnp.sum(err2 * m, -1) / jnp.maximum(jnp.sum(m, -1), 1.0))


def foot_load(traj, skip_s: float = 0.0, dt: float | None = None) -> jnp.ndarray:
    """(B,) mean total vertical GRF (heel + toe, both feet) [BW] over alive samples with
    t >= skip_s (0 when no such sample)."""
    dt = _dt(traj, dt)
    g = jnp.sum(traj.grf_heel + traj.grf_toe, -1)                           # (B, T)
    return gait_costs.masked_mean(g, gait_costs.sample_mask(traj, skip_s, dt))


def reference_targets(reference=None) -> tuple[float, float]:
    """(speed [m/s], stride time [s]) of the human reference: those of ``reference`` when it
    is a :class:`~mjxgait.analysis.reference.Reference` with finite values, else of the
    shipped default (Falisse 2019 subject 1: 1.3175 m/s, 1.0464 s)."""
    from mjxgait.analysis.reference import Reference, load_default_reference
    r = reference if isinstance(reference, Reference) else None
    if r is None or not (np.isfinite(r.speed_m_s) and np.isfinite(r.stride_time_s)):
        r = load_default_reference()
    return float(r.speed_m_s), float(r.stride_time_s)


def evaluate(traj, weights: dict, *, reference=None, target_speed: float | None = None,
             target_period: float | None = None, fail_fitness: float = -1e6, dt: float | None = None,
             xcorr_kw: dict | None = None, target_foot_load: float = TARGET_FOOT_LOAD,
             cost_kw: dict | None = None):
    """Weighted composite fitness (higher = better) and every term separately.

    Returns ``(fitness (B,), terms)`` where ``terms`` maps each computed term name (see
    module table; all cheap terms always, xcorr terms when weighted or a reference given)
    to a (B,) array; ``terms["fell"]`` is also included. Defaults of the targets are the
    reference's speed and stride time (:func:`reference_targets`; ``None`` = those). ``cost_kw``: keyword arguments of
    :func:`mjxgait.analysis.gait_costs.cost_terms` (``joint_range`` enables ``limit``).
    """
    unknown = set(weights) - set(TERMS)
    if unknown:
        raise ValueError(f"unknown objective terms {sorted(unknown)}; known: {list(TERMS)}")
    dt = _dt(traj, dt)
    if target_speed is None or target_period is None:
        ref_speed, ref_period = reference_targets(reference)
        target_speed = ref_speed if target_speed is None else target_speed
        target_period = ref_period if target_period is None else target_period
    d = distance_walked(traj)
    w = positive_work(traj, dt)
    sp = d / (traj.alive.shape[-1] * dt)
    terms = {"distance": d, "speed": sp, "work": w, "optimval": 100.0 * d - w,
             "alive": jnp.mean(traj.alive.astype(jnp.float32), -1),
             "fell": (~jnp.all(traj.alive, -1)).astype(jnp.float32),
             "speed_target": -jnp.abs(sp - target_speed)}
    skip = float((xcorr_kw or {}).get("skip_s", 2.0))
    terms["foot_load"] = -jnp.abs(foot_load(traj, skip, dt) - target_foot_load)
    ckw = dict(cost_kw or {})
    ref_curves = ckw.pop("ref_curves", None)
    terms.update(gait_costs.cost_terms(traj, speed=sp, skip_s=skip, dt=dt, **ckw))
    if any(weights.get(k, 0) for k in gait_costs.EVENT_TERMS):
        if ref_curves is None:
            from mjxgait.analysis.gait_measures import reference_curves
            from mjxgait.analysis.reference import load_default_reference
            ref_curves = reference_curves(load_default_reference())
        terms.update(gait_costs.event_terms(traj, ref_curves, skip_s=skip, dt=dt))
    xw = ("xcorr", "period_target", "joint_rmse", "grf_rmse")
    if any(weights.get(k, 0) for k in xw) or reference is not None:
        xkw = dict(xcorr_kw or {})
        xr = xcorr_terms(traj, reference, dt=dt, **xkw)
        terms["xcorr"], terms["period_target"] = xr[0], -jnp.abs(xr[1] - target_period)
        sig_names = xkw.get("signals", DEFAULT_XCORR_SIGNALS)
        from mjxgait.analysis.reference import load_default_reference
        for term, group in (("joint_rmse", JOINT_NAMES), ("grf_rmse", GRF_NAMES)):
            names = [n for n in sig_names if n in group]
            if names:
                ref = reference if reference is not None else load_default_reference(names)
                terms[term] = -pattern_rmse(traj, ref, names, xr[1], xr[2], dt=dt, skip_s=skip)
    missing = [k for k, v in weights.items() if float(v) != 0.0 and k not in terms]
    if missing:
        raise ValueError(f"objective terms {missing} need their signals in the cross-correlation "
                         f"(joint_rmse: joints; grf_rmse: objective.signals with 'grf')")
    fit = sum(float(v) * terms[k] for k, v in weights.items() if float(v) != 0.0)
    fit = jnp.zeros_like(d) + fit
    return jnp.where(jnp.isfinite(fit), fit, fail_fitness), terms
