"""Physiological cost terms of harness-free walking, after SCONE's gait measures.

SCONE's gait tutorials (Geijtenbeek 2019, "SCONE: open source software for predictive
simulation of biological motion", JOSS 4:1421; its ``GaitMeasure``, ``EffortMeasure``,
``ReactionForceMeasure`` and ``DofLimitMeasure``) score a walk by: no fall and a speed in a
band, effort, ground reaction forces above a threshold, and joint-limit torques. These
functions compute the same kind of terms on a batched :class:`~mjxgait.core.types.Trajectory`
(leading batch axis B, T samples), over the alive samples with ``t >= skip_s``. Every
term is "higher is better" (0 at best, negative otherwise) and is jit/vmap-safe.

============== ============================================================================
speed_band     -(relu(lo - v) + relu(v - hi)) [m/s], v = distance / duration; band
               default 1.1-1.4 m/s (typical healthy adult comfortable speed)
effort         -mean over samples and muscles of activation^3 [1] (the activation-cubed
               effort of Ackermann & van den Bogert 2010, J Biomech 43:1055, used by SCONE's
               ``EffortMeasure`` measure ``CubedMuscleActivation``)
grf_excess     -mean over samples of sum over feet of relu(vGRF - 1.5) [BW]: impact
               spikes (SCONE's ``ReactionForceMeasure``: penalise > 1.5 BW per foot)
limit          -mean over samples and the knee/ankle joints of the limit engagement
               relu((q - (q_hi - margin)) / margin) + relu(((q_lo + margin) - q) / margin)
               [1] (1 = resting on the limit; a proxy of SCONE's ``DofLimitMeasure`` torque,
               whose limit spring torque grows with the penetration)
trunk          -RMS of the trunk lean about ``trunk_target`` [rad] (head/trunk stability)
stance         from the chatter-proof events of :mod:`mjxgait.analysis.gait_measures`: -(|stance -
               0.61| + |double support - 0.22| + flight + 0.1 relu(onsets per stride - 1))
               [1], feet averaged; a missing measure (no complete stride) counts 1 each.
               Targets: healthy adults at comfortable speed (Perry & Burnfield 2010, ch. 1:
               stance ~60-62 %, double support ~20-22 % of the gait cycle)
hs_corr        mean Pearson r of the hip, knee, ankle and vGRF cycles against the
               reference aligned at heel strike (no best shift), feet averaged, in [-1, 1];
               -1 where there is no complete stride
============== ============================================================================
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from mjxgait.analysis.gait_measures import BODY_MASS_KG  # the Experiment passes its model's mass
from mjxgait.core.types import JOINT_NAMES, Trajectory

COST_TERMS = ("speed_band", "effort", "grf_excess", "limit", "trunk", "cot")
EVENT_TERMS = ("stance", "hs_corr")
STANCE_TARGET, DOUBLE_SUPPORT_TARGET = 0.61, 0.22
#: joints whose limits :func:`limit_engagement` watches (knee extension, ankle both ways)
LIMIT_JOINTS = ("knee_r", "ankle_r", "knee_l", "ankle_l")


def sample_mask(traj: Trajectory, skip_s: float, dt: float) -> jax.Array:
    """(B, T) float mask of alive samples at or after ``skip_s`` (sample i at t = (i+1) dt)."""
    t = dt * (1 + jnp.arange(traj.alive.shape[-1], dtype=jnp.float32))
    return (traj.alive & (t >= skip_s)).astype(jnp.float32)


def masked_mean(x: jax.Array, m: jax.Array) -> jax.Array:
    """Masked mean over the last axis: x, m (..., T) -> (...,); 0 where nothing is masked
    in; non-finite x count as 0."""
    x = jnp.where(jnp.isfinite(x), x, 0.0)
    return jnp.sum(x * m, -1) / jnp.maximum(jnp.sum(m, -1), 1.0)


def speed_band(speed: ArrayLike, lo: float = 1.1, hi: float = 1.4) -> jax.Array:
    """(B,) -(relu(lo - v) + relu(v - hi)) [m/s]."""
    return -(jnp.maximum(lo - speed, 0.0) + jnp.maximum(speed - hi, 0.0))


def effort(traj: Trajectory, m: jax.Array) -> jax.Array:
    """(B,) -mean activation^3 over masked samples and all muscles."""
    a = jnp.clip(traj.activation, 0.0, 1.0)
    return -masked_mean(jnp.mean(a ** 3, -1), m)


def cost_of_transport(traj: Trajectory, skip_s: float, dt: float, body_mass: float = BODY_MASS_KG) -> jax.Array:
    """(B,) -gross metabolic cost of transport [J/kg/m] from ``skip_s`` to the end (or the
    fall, where the record freezes): energy (``traj.metabolic_energy``, Bhargava 2004 +
    basal) / (body mass * forward pelvis distance), the distance floored at 0.1 m so a
    candidate standing still pays its energy per 0.1 m (SCONE's cost of transport measure)."""
    k = max(int(round(skip_s / dt)) - 1, 0)
    e = traj.metabolic_energy
    d = traj.pelvis_pos[..., -1, 0] - traj.pelvis_pos[..., k, 0]
    return -(e[..., -1] - e[..., k]) / (body_mass * jnp.maximum(d, 0.1))


def grf_excess(traj: Trajectory, m: jax.Array, threshold: float = 1.5) -> jax.Array:
    """(B,) -mean over masked samples of sum over feet relu(vGRF_foot - threshold) [BW]."""
    g = traj.grf_heel + traj.grf_toe                                         # (B, T, 2)
    return -masked_mean(jnp.sum(jnp.maximum(g - threshold, 0.0), -1), m)


def limit_engagement(traj: Trajectory, m: jax.Array, joint_range: ArrayLike,
                     margin: float = 0.035) -> jax.Array:
    """(B,) -mean limit engagement of :data:`LIMIT_JOINTS` (see module table).

    joint_range: (6, 2) [rad] lower/upper limits in JOINT_NAMES order (from the model's
    ``jnt_range``); margin [rad] (default 2 deg) over which the engagement ramps 0 -> 1.
    """
    idx = jnp.asarray([JOINT_NAMES.index(j) for j in LIMIT_JOINTS])
    rng = jnp.asarray(joint_range, jnp.float32)[idx]                         # (4, 2)
    q = traj.joint_angle[..., idx]                                           # (B, T, 4)
    hi = jnp.maximum(q - (rng[:, 1] - margin), 0.0) / margin
    lo = jnp.maximum((rng[:, 0] + margin) - q, 0.0) / margin
    return -masked_mean(jnp.mean(hi + lo, -1), m)


def trunk_rms(traj: Trajectory, m: jax.Array, target: float = 0.0) -> jax.Array:
    """(B,) -RMS of trunk_angle - target over masked samples [rad]."""
    return -jnp.sqrt(masked_mean((traj.trunk_angle - target) ** 2, m))


def cost_terms(traj: Trajectory, *, speed: ArrayLike, skip_s: float, dt: float,
               joint_range: ArrayLike | None = None, speed_lo: float = 1.1, speed_hi: float = 1.4,
               grf_threshold: float = 1.5, trunk_target: float = 0.0,
               body_mass: float = BODY_MASS_KG) -> dict[str, jax.Array]:
    """All :data:`COST_TERMS` as a dict of (B,) arrays (``limit`` only with ``joint_range``
    (6, 2) [rad]; ``cot`` only with a metabolic record); speed (B,) [m/s], skip_s and dt
    [s], body_mass [kg]."""
    m = sample_mask(traj, skip_s, dt)
    out = {"speed_band": speed_band(speed, speed_lo, speed_hi), "effort": effort(traj, m),
           "grf_excess": grf_excess(traj, m, grf_threshold),
           "trunk": trunk_rms(traj, m, trunk_target)}
    if getattr(traj, "metabolic_energy", None) is not None:
        out["cot"] = cost_of_transport(traj, skip_s, dt, body_mass)
    if joint_range is not None:
        out["limit"] = limit_engagement(traj, m, joint_range)
    return out


def _nan_to(x: jax.Array, v: float) -> jax.Array:
    return jnp.where(jnp.isfinite(x), x, v)


def event_terms(traj: Trajectory, ref_curves: ArrayLike, *, skip_s: float, dt: float) -> dict[str, jax.Array]:
    """:data:`EVENT_TERMS` as (B,) arrays from :func:`mjxgait.analysis.gait_measures.gait_measures`.

    ref_curves: (4, n_ref) right hip, knee, ankle [rad] and vGRF [BW] of the reference
    (``gait_measures.reference_curves``)."""
    from mjxgait.analysis.gait_measures import gait_measures
    g = gait_measures(traj.grf_heel, traj.grf_toe, traj.joint_angle, traj.trunk_angle,
                      traj.pelvis_pos, traj.alive, jnp.asarray(ref_curves, jnp.float32),
                      dt=dt, t_start=dt, skip_s=skip_s)
    st = jnp.mean(_nan_to(jnp.abs(g.stance_fraction - STANCE_TARGET), 1.0), -1)
    ds = _nan_to(jnp.abs(g.double_support - DOUBLE_SUPPORT_TARGET), 1.0)
    fl = _nan_to(g.flight_fraction, 1.0)
    ch = jnp.mean(_nan_to(jnp.maximum(g.onsets_per_stride - 1.0, 0.0), 10.0), -1)
    corr = jnp.mean(_nan_to(g.corr, -1.0), axis=(-2, -1))
    return {"stance": -(st + ds + fl + 0.1 * ch), "hs_corr": corr}
