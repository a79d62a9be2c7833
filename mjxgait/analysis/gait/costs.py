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
               ``objective.speed_band`` (1.1-1.4 m/s, typical healthy adult comfortable speed)
effort         -mean over samples and muscles of activation^3 [1] (the activation-cubed
               effort of Ackermann & van den Bogert 2010, J Biomech 43:1055, used by SCONE's
               ``EffortMeasure`` measure ``CubedMuscleActivation``)
grf_excess     -mean over samples of sum over feet of relu(vGRF - threshold) [BW]: impact
               spikes (SCONE's ``ReactionForceMeasure``: penalise > 1.5 BW per foot;
               ``objective.grf_threshold``)
limit          -mean over samples and the knee/ankle joints of the limit engagement
               relu((q - (q_hi - margin)) / margin) + relu(((q_lo + margin) - q) / margin)
               [1] (1 = resting on the limit; a proxy of SCONE's ``DofLimitMeasure`` torque,
               whose limit spring torque grows with the penetration)
trunk          -RMS of the trunk lean about ``objective.trunk_target`` [rad] (head/trunk stability)
stance         from the chatter-proof events of :mod:`mjxgait.analysis.gait.measures`: -(|stance -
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

from mjxgait.analysis.gait.measures import gait_measures
from mjxgait.analysis.gait.ops import masked_mean
from mjxgait.core.types import JOINT_NAMES, Trajectory

STANCE_TARGET, DOUBLE_SUPPORT_TARGET = 0.61, 0.22
#: joints whose limits :func:`limit_engagement` watches (knee extension, ankle both ways)
LIMIT_JOINTS = ("knee_r", "ankle_r", "knee_l", "ankle_l")


def sample_mask(traj: Trajectory, skip_s: float, dt: float) -> jax.Array:
    """(B, T) float mask of alive samples at or after ``skip_s`` (sample i at t = (i+1) dt)."""
    t = dt * (1 + jnp.arange(traj.alive.shape[-1], dtype=jnp.float32))
    return (traj.alive & (t >= skip_s)).astype(jnp.float32)


def speed_band(speed: ArrayLike, lo: float, hi: float) -> jax.Array:
    """(B,) -(relu(lo - v) + relu(v - hi)) [m/s]; band [lo, hi] [m/s] (``objective.speed_band``)."""
    return -(jnp.maximum(lo - speed, 0.0) + jnp.maximum(speed - hi, 0.0))


def effort(traj: Trajectory, m: jax.Array) -> jax.Array:
    """(B,) -mean activation^3 over masked samples and all muscles."""
    a = jnp.clip(traj.activation, 0.0, 1.0)
    return -masked_mean(jnp.mean(a ** 3, -1), m)


def cost_of_transport(traj: Trajectory, skip_s: float, dt: float, body_mass: float) -> jax.Array:
    """(B,) -gross metabolic cost of transport [J/kg/m] from ``skip_s`` to the end (or the
    fall, where the record freezes): energy (``traj.metabolic_energy``, Bhargava 2004 +
    basal) / (body mass * forward pelvis distance), the distance floored at 0.1 m so a
    candidate standing still pays its energy per 0.1 m (SCONE's cost of transport measure)."""
    k = max(int(round(skip_s / dt)) - 1, 0)
    e = traj.metabolic_energy
    d = traj.pelvis_pos[..., -1, 0] - traj.pelvis_pos[..., k, 0]
    return -(e[..., -1] - e[..., k]) / (body_mass * jnp.maximum(d, 0.1))


def grf_excess(traj: Trajectory, m: jax.Array, threshold: float) -> jax.Array:
    """(B,) -mean over masked samples of sum over feet relu(vGRF_foot - threshold) [BW]
    (threshold [BW]: ``objective.grf_threshold``)."""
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


def trunk_rms(traj: Trajectory, m: jax.Array, target: float) -> jax.Array:
    """(B,) -RMS of trunk_angle - target [rad] over masked samples (``objective.trunk_target``)."""
    return -jnp.sqrt(masked_mean((traj.trunk_angle - target) ** 2, m))


def _nan_to(x: jax.Array, v: float) -> jax.Array:
    return jnp.where(jnp.isfinite(x), x, v)


def event_terms(traj: Trajectory, ref_curves: ArrayLike, *, skip_s: float, dt: float) -> dict[str, jax.Array]:
    """The ``stance`` and ``hs_corr`` terms as (B,) arrays from :func:`gait_measures`.

    ref_curves: (4, n_ref) right hip, knee, ankle [rad] and vGRF [BW] of the reference
    (:func:`mjxgait.analysis.gait.measures.reference_curves`)."""
    g = gait_measures(traj.grf_heel, traj.grf_toe, traj.joint_angle, traj.trunk_angle,
                      traj.pelvis_pos, traj.alive, jnp.asarray(ref_curves, jnp.float32),
                      dt=dt, t_start=dt, skip_s=skip_s)
    st = jnp.mean(_nan_to(jnp.abs(g.stance_fraction - STANCE_TARGET), 1.0), -1)
    ds = _nan_to(jnp.abs(g.double_support - DOUBLE_SUPPORT_TARGET), 1.0)
    fl = _nan_to(g.flight_fraction, 1.0)
    ch = jnp.mean(_nan_to(jnp.maximum(g.onsets_per_stride - 1.0, 0.0), 10.0), -1)
    corr = jnp.mean(_nan_to(g.corr, -1.0), axis=(-2, -1))
    return {"stance": -(st + ds + fl + 0.1 * ch), "hs_corr": corr}
