"""Host side of the robust gait measures: JSON-ready ``gait`` dict and acceptance bands.

:func:`gait_dict` turns one candidate's :class:`~mjxgait.analysis.gait.measures.GaitMeasures`
(numpy) into plain floats / lists (rounded, NaN -> None, units in the key names, per-foot
lists ordered [right, left]); :func:`acceptance` checks it against human-walking bands
(mjxgait issue 12); :func:`summarise_gait` does both for a batched ``Trajectory``.
"""
from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from jax.typing import ArrayLike

from mjxgait.analysis.gait.fidelity import fidelity_measures
from mjxgait.analysis.gait.measures import GaitMeasures, measures_from_trajectory
from mjxgait.analysis.reference import Reference
from mjxgait.core.types import Trajectory

JOINTS = ("hip", "knee", "ankle")
SIDES = ("r", "l")

#: name -> (measure key in the gait dict, (low, high) band with None = open; per foot ->
#: every foot must pass). Bands: mjxgait issue 12 (healthy adult walking).
BANDS: dict[str, tuple[str, tuple[float | None, float | None]]] = {
    "speed": ("speed_m_s", (1.0, 1.5)),
    "cadence": ("cadence_steps_min", (90.0, 130.0)),
    "foot_load": ("foot_load_bw", (0.9, None)),
    "stance": ("stance_fraction", (0.55, 0.68)),
    "double_support": ("double_support", (0.15, 0.32)),
    "flight": ("flight_fraction", (None, 0.02)),
    "onsets_per_stride": ("onsets_per_stride", (None, 1.3)),
    "grf_peak": ("grf_max_bw", (None, 1.6)),
    "double_humped": ("grf_trough_peak_ratio", (0.6, 0.92)),
    "knee_lr_flexion": ("knee_lr_flexion_deg", (10.0, 28.0)),
    "knee_limit_stance": ("knee_limit_stance", (None, 0.05)),
    "trunk_lean": ("trunk_lean_minmax_deg", (-10.0, 10.0)),
    "corr_hip": ("corr.hip", (0.9, None)),
    "corr_knee": ("corr.knee", (0.9, None)),
    "corr_ankle": ("corr.ankle", (0.7, None)),
    "corr_grf": ("corr.grf", (0.85, None)),
    "crms_hip": ("crms_deg.hip", (None, 8.0)),
    "crms_knee": ("crms_deg.knee", (None, 8.0)),
    "crms_ankle": ("crms_deg.ankle", (None, 8.0)),
    # how human it looks (mjxgait.analysis.gait.fidelity; issue 22's bands)
    "knee_hs_flexion": ("knee_hs_flexion_deg", (None, 10.0)),
    "heel_strike_first": ("heel_first_share", (0.9, None)),
    "ankle_df_stance": ("ankle_df_stance_peak_deg", (5.0, None)),
    "mean_activation": ("mean_activation", (None, 0.15)),
    "saturation": ("saturated_share", (None, 0.10)),
    "cost_of_transport": ("cost_of_transport_j_kg_m", (2.0, 4.5)),
}
#: The bands of the first gait acceptance (19 + no_fall = the "20 bands" of earlier runs).
CORE_BANDS = tuple(list(BANDS)[:19])


#: A passing band value "near its edge": inside the band by less than this share of the band's
#: scale (:func:`band_scale`). On another CPU a chaotic gait's values move (XLA's CPU code
#: differs with the instruction set; a 20-s gait's band values moved by about 1 %), so a pass
#: this close to an edge is reported as such and never claimed by a shipped file
#: (:mod:`mjxgait.output.shipped`).
EDGE_MARGIN = 0.02


def band_scale(lo: float | None, hi: float | None) -> float:
    """The scale a band's margin is a share of: its width ``hi - lo`` when it has two edges,
    else the size of its one edge (1 for an edge at 0)."""
    if lo is not None and hi is not None:
        return float(hi - lo)
    edge = lo if lo is not None else hi
    return abs(float(edge)) or 1.0


def clearance(value: Any, band: tuple[float | None, float | None]) -> float | None:
    """How far ``value`` (a number or a per-foot list) lies inside ``band`` = (lo, hi), in
    units of :func:`band_scale`: the smallest signed distance to an edge over the feet,
    positive inside, negative outside. None if a value is missing (not measurable)."""
    lo, hi = band
    vals = value if isinstance(value, list) else [value]
    if not vals or any(v is None for v in vals):
        return None
    scale = band_scale(lo, hi)
    d = [min((v - lo) if lo is not None else math.inf, (hi - v) if hi is not None else math.inf)
         for v in map(float, vals)]
    return min(d) / scale


def leg_length_m(mj_model: mujoco.MjModel) -> float:
    """Hip-joint height above the lowest point of the foot contact spheres with every
    joint at 0 (straight leg), from a MuJoCo model of gait2d [m]."""
    d = mujoco.MjData(mj_model)
    d.qpos[:] = 0.0
    mujoco.mj_forward(mj_model, d)
    hip = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, "hip_r")
    geoms = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("heel_r", "toe_r")]
    low = min(d.geom_xpos[g][2] - mj_model.geom_size[g][0] for g in geoms)
    return float(d.xanchor[hip][2] - low)


def _num(x: ArrayLike, nd: int) -> float | list | None:
    """Scalar/array -> rounded float / nested list, NaN and inf -> None."""
    a = np.asarray(x, np.float64)
    if a.ndim:
        return [_num(v, nd) for v in a]
    v = float(a)
    return round(v, nd) if math.isfinite(v) else None


def gait_dict(m: GaitMeasures, *, fell: bool | None = None) -> dict[str, Any]:
    """One candidate's measures (numpy leaves, no batch axis) -> JSON-ready dict."""
    g = {k: np.asarray(v) for k, v in m._asdict().items()}
    peaks = g["grf_peaks_bw"]                                    # (2, 3)
    ratio = peaks[:, 1] / np.maximum(peaks[:, 0], peaks[:, 2])
    per = lambda a, nd=4: _num(a, nd)  # noqa: E731
    d = {
        "period_s": per(g["period_s"]), "cadence_steps_min": per(g["cadence_steps_min"], 2),
        "stride_length_m": per(g["stride_length_m"]), "speed_m_s": per(g["speed_m_s"]),
        "froude": per(g["froude"]), "step_asymmetry": per(g["step_asymmetry"]), "n_strides": [int(v) for v in g["n_strides"]],
        "stance_fraction": per(g["stance_fraction"]), "loaded_fraction": per(g["loaded_fraction"]),
        "double_support": per(g["double_support"]), "flight_fraction": per(g["flight_fraction"]),
        "onsets_per_stride": per(g["onsets_per_stride"], 3),
        "heel_loading": per(g["heel_loading"]), "toe_loading": per(g["toe_loading"]),
        "foot_load_bw": per(g["foot_load_bw"]), "harness_load_bw": per(g["harness_load_bw"]),
        "grf_peaks_bw": per(np.nanmean(peaks, 0) if np.isfinite(peaks).any() else peaks[0]),
        "grf_peaks_bw_per_foot": per(peaks), "grf_trough_peak_ratio": per(ratio),
        "grf_max_bw": per(g["grf_max_bw"]),
        "knee_lr_flexion_deg": per(g["knee_lr_flexion_deg"], 2),
        "knee_lr_flexion_rel_deg": per(g["knee_lr_flexion_rel_deg"], 2),
        "knee_limit_stance": per(g["knee_limit_stance"]),
        "ankle_pf_peak_deg": per(g["ankle_pf_peak_deg"], 2),
        "ankle_pf_phase_pct": per(g["ankle_pf_phase_pct"], 1),
        "trunk_lean_deg": {"mean": per(g["trunk_lean_mean_deg"], 2), "range": per(g["trunk_lean_range_deg"], 2),
                           "min": per(g["trunk_lean_min_deg"], 2), "max": per(g["trunk_lean_max_deg"], 2)},
        "trunk_lean_minmax_deg": per([g["trunk_lean_min_deg"], g["trunk_lean_max_deg"]], 2),
        "corr": {n: per(g["corr"][:, i]) for i, n in enumerate((*JOINTS, "grf"))},
        "crms_deg": {n: per(g["crms"][:, i], 2) for i, n in enumerate(JOINTS)},
        "crms_grf_bw": per(g["crms"][:, 3]),
        "joints": {f"{j}_{s}": {"r": per(g["corr"][k, i]), "rms_deg": per(g["crms"][k, i], 2)}
                   for k, s in enumerate(SIDES) for i, j in enumerate(JOINTS)},
        "units": {"per_foot": "[right, left]", "fractions": "share of whole-cycle time (stance "
                  "shares: of that foot's stance)", "grf": "body weights", "angles": "deg",
                  "corr": "Pearson r vs human reference aligned at heel strike",
                  "crms": "RMS after removing each curve's mean"},
    }
    if fell is not None:
        d["fell"] = bool(fell)
    return d


_ABSENT = object()


def _get(d: dict, key: str) -> Any:
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return _ABSENT
        d = d[part]
    return d


def acceptance(measures: dict[str, Any]) -> dict[str, Any]:
    """Check a :func:`gait_dict` against :data:`BANDS` -> {item: {value, band, pass}} plus
    ``no_fall`` (if ``fell`` is known) and ``all_pass``. A per-foot list passes only if
    every entry is inside the band; a missing value (None) fails. A band whose measure the
    dict does not hold at all (a :func:`gait_dict` without the fidelity measures of
    :func:`summarise_gait`) is left out."""
    out = {}
    for name, (key, (lo, hi)) in BANDS.items():
        v = _get(measures, key)
        if v is _ABSENT:
            continue
        vals = v if isinstance(v, list) else [v]
        ok = bool(vals) and all(x is not None and (lo is None or x >= lo) and (hi is None or x <= hi)
                                for x in vals)
        out[name] = {"value": v, "band": [lo, hi], "pass": ok}
    if "fell" in measures:
        out["no_fall"] = {"value": measures["fell"], "band": [False, False], "pass": not measures["fell"]}
    out["all_pass"] = all(item["pass"] for item in out.values())
    return out


def summarise_gait(traj: Trajectory, ref: Reference | ArrayLike, *, leg_length: float, body_mass: float,
                   skip_s: float = 0.0, dt: float | None = None, index: int = 0,
                   with_measures: bool = False,
                   **kw: Any) -> dict[str, Any] | tuple[dict[str, Any], GaitMeasures]:
    """Batched ``Trajectory`` -> ``gait`` dict of candidate ``index`` with ``acceptance``
    (and that candidate's numpy ``GaitMeasures`` too if ``with_measures``). The model's
    facts: ``leg_length`` [m] (:func:`leg_length_m`) for the Froude number, ``body_mass``
    [kg] to normalise the metabolic measures."""
    m = measures_from_trajectory(traj, ref, dt=dt, skip_s=skip_s, leg_length=leg_length, **kw)
    one = GaitMeasures(*(np.asarray(v)[index] for v in m))
    alive = np.asarray(traj.alive)
    d = gait_dict(one, fell=not bool(np.all(alive.reshape(-1, alive.shape[-1])[index])))
    lead = np.asarray(traj.t).ndim - 1                      # batch axes in front of time
    tr1 = type(traj)(*(None if v is None else np.asarray(v).reshape(-1, *np.asarray(v).shape[lead:])[index]
                       for v in traj))
    d.update(fidelity_measures(tr1, one.hs, one.to, skip_s=skip_s, body_mass=body_mass))
    d["acceptance"] = acceptance(d)
    return (d, one) if with_measures else d
