"""Gait-lab measures of how human a gait looks, beyond timing and the GRF shape (host side,
numpy, one candidate): knee flexion at heel strike, which part of the foot lands first,
stance dorsiflexion, muscle activation level and saturation, and the metabolic cost of
transport. They use the heel strikes and toe-offs of
:func:`mjxgait.analysis.gait.measures.measures_from_trajectory` (sample indices, T =
none) so both share one event system.

Human reference values (healthy adults at self-selected speed, e.g. Perry & Burnfield 2010;
Winter 2009; Waters & Mulroy 1999 for energy): knee flexion at initial contact about
0-7 deg; heel strike first in almost every stride; peak stance dorsiflexion about 10 deg;
surface EMG well below maximal, so mean activation about 0.1; gross metabolic cost of
transport about 3.3 J/kg/m (about 2.0-4.5 over the model choices and speeds).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mjxgait.core.types import MUSCLE_NAMES

DEG = 180.0 / np.pi
KNEE, ANKLE = (1, 4), (2, 5)           # joint columns [right, left] (JOINT_NAMES order)
CONTACT_BW = 0.02                      # [BW] a heel / toe sphere counts as touching above this
SATURATED = 0.95                       # activation counted as saturated
METABOLICS_MODEL = "Bhargava et al. 2004 (OpenSim 4.6 defaults) + basal 1.2 W/kg, gross"


def _strides(hs: np.ndarray, to: np.ndarray, t: np.ndarray, skip_s: float):
    """Per foot: list of (i0, i1, i_to) for complete strides starting after ``skip_s``."""
    T = len(t)
    out = []
    for s in range(2):
        rows = []
        for k in range(hs.shape[1] - 1):
            i0, i1 = int(hs[s, k]), int(hs[s, k + 1])
            if i0 < T and i1 < T and t[i0] >= skip_s - 1e-6:
                rows.append((i0, i1, min(int(to[s, k]), i1)))
        out.append(rows)
    return out


def _heel_first(heel: np.ndarray, toe: np.ndarray, i0: int, i_to: int) -> bool:
    """The heel touches at or before the toe in the stance that starts near sample i0."""
    lo = max(i0 - 3, 0)
    h = np.nonzero(heel[lo:i_to] > CONTACT_BW)[0]
    f = np.nonzero(toe[lo:i_to] > CONTACT_BW)[0]
    if not len(h):
        return False
    return not len(f) or h[0] <= f[0]


def fidelity_measures(traj, hs: np.ndarray, to: np.ndarray, *, skip_s: float, body_mass: float) -> dict[str, Any]:
    """One candidate's ``traj`` (numpy leaves, no batch axis) -> JSON-ready measures:
    ``knee_hs_flexion_deg``, ``heel_first_share``, ``ankle_df_stance_peak_deg`` ([right,
    left], means over strides), ``mean_activation`` (18 muscles, heel strike to heel strike
    window), ``saturated_share`` (largest share of that window any muscle spends at >= 0.95)
    with ``saturated_muscle``, and ``metabolic_power_w_kg`` / ``cost_of_transport_j_kg_m``
    (gross, over the same window; None without a metabolic record). None where no stride."""
    t = np.asarray(traj.t)
    q = np.asarray(traj.joint_angle)
    heel, toe = np.asarray(traj.grf_heel), np.asarray(traj.grf_toe)
    strides = _strides(np.asarray(hs), np.asarray(to), t, skip_s)
    out: dict[str, Any] = {"knee_hs_flexion_deg": [], "heel_first_share": [], "ankle_df_stance_peak_deg": []}
    for s, rows in enumerate(strides):
        if not rows:
            for k in out:
                out[k].append(None)
            continue
        out["knee_hs_flexion_deg"].append(round(float(np.mean([-q[i0, KNEE[s]] * DEG for i0, _, _ in rows])), 2))
        out["heel_first_share"].append(round(float(np.mean([_heel_first(heel[:, s], toe[:, s], i0, it)
                                                            for i0, _, it in rows])), 3))
        out["ankle_df_stance_peak_deg"].append(round(float(np.mean(
            [np.max(q[i0:max(it, i0 + 1), ANKLE[s]]) * DEG for i0, _, it in rows])), 2))
    starts = [r[0] for rows in strides for r in rows]
    ends = [r[1] for rows in strides for r in rows]
    if not starts:
        out.update(mean_activation=None, saturated_share=None, saturated_muscle=None,
                   metabolic_power_w_kg=None, cost_of_transport_j_kg_m=None)
        return out
    a, b = min(starts), max(ends)
    act = np.asarray(traj.activation)[a:b]
    sat = np.mean(act >= SATURATED, axis=0)
    out["mean_activation"] = round(float(np.mean(act)), 4)
    out["saturated_share"] = round(float(np.max(sat)), 4)
    out["saturated_muscle"] = MUSCLE_NAMES[int(np.argmax(sat))]
    e = getattr(traj, "metabolic_energy", None)
    if e is None:
        out["metabolic_power_w_kg"] = out["cost_of_transport_j_kg_m"] = None
    else:
        e = np.asarray(e)
        energy, dist = float(e[b] - e[a]), float(traj.pelvis_pos[b, 0] - traj.pelvis_pos[a, 0])
        out["metabolic_power_w_kg"] = round(energy / (float(t[b] - t[a]) * body_mass), 3)
        out["cost_of_transport_j_kg_m"] = round(energy / (body_mass * dist), 3) if dist > 0.05 else None
    out["metabolics_model"] = METABOLICS_MODEL
    return out
