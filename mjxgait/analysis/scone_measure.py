"""SCONE's gait objective of one rollout, as SCONE's measures define it.

The case ``f0914m.GH2010v7.S10CW.D10`` (its ``config.scone``) scores a simulation with a
``CompositeMeasure`` of three measures, minimised; its .par ``2846_0.518_0.517.par`` scored
0.517 (the generation's best; 0.518 is the generation median). Sources: opensim-org/SCONE
at 02840feee25d4a243beb3977c35bb144e49b4f64 (the last commit that touched the case), files
under ``src/sconelib/scone/``:

- ``measures/Measure.cpp`` ``GetWeightedResult``: a measure contributes
  ``weight * (result + offset)``, or 0 when ``threshold != 0`` and ``result + offset <
  threshold``. ``measures/CompositeMeasure.cpp``: the total is the sum.
- **Gait** (``measures/GaitMeasure.cpp``), weight 100, threshold 0.05, termination_height
  0.85, min_velocity 1.0 (0.5 in Tutorial 4c's MeasureGait05); defaults load_threshold 0.1,
  min_step_duration 0.1 s, initiation_steps 2, base_bodies "toes_l toes_r". The run ends when
  the whole-body COM height falls below 0.85 of its initial value. Gait distance = the mean
  of the two smallest of {COM x, toes_l COM x, toes_r COM x}. A step is added when a leg's
  load rises to >= 0.1 BW (``HasNewFootContact``, the first sample only initialises) more
  than 0.1 s after the previous step (the first: after t = 0), and one more at the end.
  Step k: dt_k, length_k (gait-distance change), v_k = length_k / dt_k, penalty = the
  violation of [min_velocity, max_velocity] (``core/Range.h``), norm_vel = clamp(1 -
  |penalty| / min_velocity, -1, 1). start = clamp(n - 2, 0, 2); S = sum over k >= start of
  dt_k norm_vel_k, T the sum of those dt_k plus (max_duration - t_end) if it ended early.
  **result = 1 - S / T**.
- **Effort** (``measures/EffortMeasure.cpp``), weight 0.1, Wang2012 with
  use_cost_of_transport: E(t) = 1.51 M + sum of the muscles' Wang 2012 rates
  (:func:`mjxgait.body.metabolics.wang2012`), integrated with the trapezoid rule
  (``core/Statistic.h`` LinearInterpolation); **result = int E dt / (M max(1, COM_x(end) -
  COM_x(0)))** [J/(kg m)], M the model mass.
- **DofLimits** (``measures/DofMeasure.cpp``, ``measures/RangePenalty.h``), symmetric (one
  child per side): ankle_angle weight 0.1, squared penalty of the position outside
  [-60, 60] **degrees**; knee_angle weight 0.01, threshold 5, absolute penalty of the limit
  force outside [0, 0] (|tau| of OpenSim's ``CoordinateLimitForce`` KneeLimit [N m]). Each
  is the time average of its samples (``Statistic::GetAverage``: trapezoid total over
  t_last - t_first).

Here the samples are the rollout's record samples (``sim.record_dt``, 10 ms; SCONE samples
every 1 ms step), plus the start state at t = 0; the effort integral uses the mean power over
each record interval (computed at every control tick by ``sim.record_body``). The leg load
is our vertical heel + toe force / BW (SCONE's |F_contact| / BW includes friction). The
knee limit torque is OpenSim's formula from the knee angle and velocity (the file's
KneeLimit: -120..-5 deg, 2 N m/deg, 0.2 N m s/deg beyond; its 0.01-deg transition is
ignored), the model's own limit matches it (models/README.md, h0914).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SCONE_FITNESS = {"gait10": 0.517, "gait05": None}       # the case's .par (its generation's best)
SCONE_MEDIAN = {"gait10": 0.518, "gait05": None}
MIN_VELOCITY = {"gait10": 1.0, "gait05": 0.5}


@dataclass(frozen=True)
class SconeMeasureConfig:
    """The measure settings of config.scone (defaults: GaitMeasure, EffortMeasure and the
    DofLimits block as the case sets them)."""

    min_velocity: float = 1.0
    max_velocity: float = 299792458.0
    termination_height: float = 0.85
    load_threshold: float = 0.1
    min_step_duration: float = 0.1
    initiation_steps: int = 2
    max_duration: float = 10.0
    gait_weight: float = 100.0
    gait_threshold: float = 0.05
    effort_weight: float = 0.1
    min_distance: float = 1.0
    ankle_weight: float = 0.1
    ankle_range_deg: tuple = (-60.0, 60.0)
    knee_weight: float = 0.01
    knee_threshold: float = 5.0
    knee_limit_deg: tuple = (-120.0, -5.0)
    knee_stiffness_nm_per_deg: float = 2.0
    knee_damping_nms_per_deg: float = 0.2


def weighted(result: float, weight: float, threshold: float = 0.0, offset: float = 0.0) -> float:
    """``Measure::GetWeightedResult`` (minimize = true)."""
    if threshold != 0 and result + offset < threshold:
        return 0.0
    return weight * (result + offset)


def average(t, x) -> float:
    """``Statistic::GetAverage`` with LinearInterpolation: trapezoid total / (t_last - t_first);
    the first sample's value when there is no time span."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if len(t) == 1 or t[-1] == t[0]:
        return float(x[0])
    return float(np.sum(0.5 * (x[1:] + x[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def gait_measure(t, com, toes_x, load, cfg: SconeMeasureConfig = SconeMeasureConfig()) -> dict:
    """SCONE's GaitMeasure on samples at times ``t`` (T,) starting at t = 0: ``com`` (T, 2)
    whole-body COM (x, height) [m], ``toes_x`` (T, 2) x of the two toes' COMs, ``load`` (T, 2)
    leg loads [BW]. Returns {result, t_end, terminated, n_steps, steps: [(t, length)],
    speed}; the samples after the termination are not used."""
    t, com, toes_x, load = (np.asarray(a, float) for a in (t, com, toes_x, load))
    gd = np.mean(np.sort(np.column_stack([com[:, 0], toes_x]), axis=1)[:, :2], axis=1)
    init_dist = prev_dist = gd[0]
    steps: list[tuple[float, float]] = []
    prev_contact = None
    end = len(t) - 1
    terminated = False
    for k in range(1, len(t)):                     # UpdateMeasure after each step
        if com[k, 1] < cfg.termination_height * com[0, 1]:
            end, terminated = k, True
            break
        contact = load[k] >= cfg.load_threshold
        if prev_contact is None:                    # HasNewFootContact: the first call initialises
            new = False
        else:
            new = bool(np.any(contact & ~prev_contact))
        prev_contact = contact
        dt = t[k] if not steps else t[k] - steps[-1][0]
        if new and dt > cfg.min_step_duration:
            steps.append((float(t[k]), float(gd[k] - prev_dist)))
            prev_dist = gd[k]
    t_end = float(t[end])
    steps.append((t_end, float(gd[end] - prev_dist)))   # ComputeResult: the final step
    n = len(steps)
    start = int(np.clip(n - cfg.initiation_steps, 0, cfg.initiation_steps))
    s_meas = s_time = 0.0
    for i, (ts, length) in enumerate(steps):
        dt = ts - steps[i - 1][0] if i > 0 else ts
        v = length / dt if dt != 0 else (math.inf if length > 0 else -math.inf if length < 0 else math.nan)
        pen = v - cfg.min_velocity if v < cfg.min_velocity else v - cfg.max_velocity if v > cfg.max_velocity else 0.0
        norm_vel = float(np.clip(1.0 - abs(pen) / cfg.min_velocity, -1.0, 1.0))
        if i >= start:
            s_meas += dt * norm_vel
            s_time += dt
    if t_end < cfg.max_duration:
        s_time += cfg.max_duration - t_end
    return {"result": 1.0 - s_meas / s_time, "t_end": t_end, "terminated": terminated, "n_steps": n,
            "start_step": start, "steps": steps, "speed": float((gd[end] - init_dist) / t_end),
            "end_index": end}


def effort_measure(t, effort_w, com_x, body_mass: float, end: int | None = None,
                   cfg: SconeMeasureConfig = SconeMeasureConfig()) -> dict:
    """SCONE's EffortMeasure (use_cost_of_transport): ``effort_w`` (T,) the Wang 2012 power
    E [W] (basal included) over the interval ending at each sample (row 0 unused), ``com_x``
    (T,) [m]; samples up to index ``end``. result = int E dt / (M max(min_distance, dx))."""
    t, e, x = np.asarray(t, float), np.asarray(effort_w, float), np.asarray(com_x, float)
    end = len(t) - 1 if end is None else int(end)
    energy = float(np.sum(e[1:end + 1] * np.diff(t[:end + 1])))
    dist = max(cfg.min_distance, float(x[end] - x[0]))
    return {"result": energy / (body_mass * dist), "energy_j": energy, "distance_m": dist}


def knee_limit_torque(q, qd, cfg: SconeMeasureConfig = SconeMeasureConfig()):
    """OpenSim ``CoordinateLimitForce`` torque [N m] (sharp transition) at knee angle ``q``
    [rad] and velocity ``qd`` [rad/s]: K (q_up - q) above, K (q_lo - q) below, minus
    damping * qd while beyond either limit; K, damping per degree as in the file."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    k = cfg.knee_stiffness_nm_per_deg * 180.0 / np.pi
    b = cfg.knee_damping_nms_per_deg * 180.0 / np.pi
    lo, hi = (np.deg2rad(v) for v in cfg.knee_limit_deg)
    up, low = q > hi, q < lo
    return np.where(up, k * (hi - q), 0.0) + np.where(low, k * (lo - q), 0.0) - np.where(up | low, b * qd, 0.0)


def dof_limits(t, ankle, knee, knee_vel, end: int | None = None,
               cfg: SconeMeasureConfig = SconeMeasureConfig()) -> dict:
    """The DofLimits block: ``ankle``, ``knee``, ``knee_vel`` (T, 2) [rad, rad/s] [right, left]."""
    t = np.asarray(t, float)
    end = len(t) - 1 if end is None else int(end)
    sl = slice(0, end + 1)
    lo, hi = cfg.ankle_range_deg
    out, total = {}, 0.0
    for i, side in enumerate("rl"):
        a = np.rad2deg(np.asarray(ankle, float)[sl, i])
        viol = np.where(a < lo, a - lo, np.where(a > hi, a - hi, 0.0))
        pa = average(t[sl], viol ** 2)
        tau = knee_limit_torque(np.asarray(knee, float)[sl, i], np.asarray(knee_vel, float)[sl, i], cfg)
        pk = average(t[sl], np.abs(tau))
        wa, wk = weighted(pa, cfg.ankle_weight), weighted(pk, cfg.knee_weight, cfg.knee_threshold)
        out[f"ankle_angle_{side}"], out[f"knee_angle_{side}"] = pa, pk
        out[f"ankle_angle_{side}.weighted"], out[f"knee_angle_{side}.weighted"] = wa, wk
        total += wa + wk
    out["result"] = total
    return out


def scone_objective(t, com, toes_x, load, effort_w, ankle, knee, knee_vel, body_mass: float,
                    cfg: SconeMeasureConfig = SconeMeasureConfig()) -> dict:
    """The case's CompositeMeasure: 100 [Gait >= 0.05] Gait + 0.1 CoT + DofLimits, from
    samples at ``t`` (T,) starting at t = 0 (see :func:`gait_measure`, :func:`effort_measure`,
    :func:`dof_limits`). Returns {total, gait, effort, dof_limits, ...} (results and
    weighted parts)."""
    g = gait_measure(t, com, toes_x, load, cfg)
    end = g["end_index"]
    e = effort_measure(t, effort_w, np.asarray(com)[:, 0], body_mass, end, cfg)
    d = dof_limits(t, ankle, knee, knee_vel, end, cfg)
    gw = weighted(g["result"], cfg.gait_weight, cfg.gait_threshold)
    ew = weighted(e["result"], cfg.effort_weight)
    return {"total": gw + ew + d["result"], "gait": g["result"], "gait.weighted": gw,
            "effort_cot": e["result"], "effort.weighted": ew, "dof_limits": d["result"],
            "t_end": g["t_end"], "terminated": g["terminated"], "n_steps": g["n_steps"],
            "gait_speed": g["speed"], "effort_distance_m": e["distance_m"], "energy_j": e["energy_j"],
            **{f"dof.{k}": v for k, v in d.items() if k != "result"}}


def config_for(kind: str, max_duration: float) -> SconeMeasureConfig:
    """``sim.scone_measure`` ("gait10" | "gait05") -> its settings (MeasureGait10/05)."""
    return SconeMeasureConfig(min_velocity=MIN_VELOCITY[kind], max_duration=float(max_duration))


def from_rollout(ex, res) -> dict:
    """SCONE's objective of one candidate's rollout ``res`` (no batch axis, as
    :func:`mjxgait.output.report.evaluate_one` returns it) of experiment ``ex`` whose
    ``sim.record_body`` is on (``sim.scone_measure`` set): the start state at t = 0 from
    :func:`mjxgait.body.init_state.init_state_mjdata`, then the record samples up to the fall."""
    import mujoco

    from mjxgait.body.init_state import init_state_mjdata
    gm, scfg = ex.gm, ex.sim_cfg
    kind = ex.cfg.sim.scone_measure
    pick = np.asarray
    tr, aux = res.traj, res.aux
    t = np.asarray(tr.t)
    alive = np.asarray(tr.alive).astype(bool)
    n = len(t) if alive.all() else int(np.argmin(alive)) + 1     # up to the sample of the fall
    d0 = init_state_mjdata(gm, scfg)
    toes = [mujoco.mj_name2id(gm.mj_model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("toes_r", "toes_l")]
    ja0 = d0.qpos[gm.joint_qpos]
    jv0 = d0.qvel[gm.joint_qvel]
    load0 = (d0.sensordata[gm.heel_touch_adr] + d0.sensordata[gm.toe_touch_adr]) / gm.body_weight
    cat = lambda a0, a: np.concatenate([np.asarray(a0, float)[None], np.asarray(a, float)[:n]])  # noqa: E731
    ja = cat(ja0, np.asarray(tr.joint_angle))
    jv = cat(jv0, pick(aux["body.joint_vel"]))
    load = cat(load0, np.asarray(tr.grf_heel) + np.asarray(tr.grf_toe))
    com = cat(d0.subtree_com[0][[0, 2]], pick(aux["body.com"]))
    toes_x = cat(d0.xipos[toes, 0], pick(aux["body.toes_x"]))
    eff = cat(0.0, pick(aux["body.wang2012_w"]))
    tt = cat(0.0, t)
    mass = float(np.sum(gm.mj_model.body_mass))
    cfg = config_for(kind, ex.cfg.duration_s)
    out = scone_objective(tt, com, toes_x, load, eff, ja[:, [2, 5]], ja[:, [1, 4]], jv[:, [1, 4]], mass, cfg)
    out["measure"] = kind
    out["min_velocity"] = cfg.min_velocity
    out["scone_published"] = SCONE_FITNESS.get(kind)
    out["scone_published_median"] = SCONE_MEDIAN.get(kind)
    out["note"] = ("SCONE's objective (mjxgait.analysis.scone_measure) of this run, minimised; SCONE's own "
                   "run of the case's 2846_0.518_0.517.par scored 0.517 (its generation's best; 0.518 is the "
                   "generation median)")
    return out


__all__ = ["SconeMeasureConfig", "weighted", "average", "gait_measure", "effort_measure",
           "knee_limit_torque", "dof_limits", "scone_objective", "config_for", "from_rollout"]
