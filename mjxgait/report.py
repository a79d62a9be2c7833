"""Evaluate ONE parameter set in full and write what a person looks at: ``summary.json``
(SPEC contract of ``simulate``), ``trajectory.npz``, figures and a video.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import gait, objectives, plots
from .experiment import Experiment
from .render import render_video
from .types import JOINT_NAMES, MUSCLE_NAMES


def dominant_frequency(x: np.ndarray, dt: float, skip: int = 0) -> float:
    """Frequency [Hz] of the largest non-DC FFT peak of ``x`` (T,) after ``skip`` samples,
    refined by parabolic interpolation; NaN for a flat signal."""
    x = np.asarray(x, np.float64)[skip:]
    if len(x) < 8 or not np.all(np.isfinite(x)) or np.std(x) < 1e-9:
        return float("nan")
    n = 8 * len(x)
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), n=n))
    k = int(np.argmax(spec[1:]) + 1)
    if 1 <= k < len(spec) - 1:
        a, b, c = spec[k - 1], spec[k], spec[k + 1]
        k = k + 0.5 * (a - c) / (a - 2 * b + c + 1e-30)
    return float(k / (n * dt))


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def cpg_frequency(ex: Experiment, aux: dict, theta_full: np.ndarray, skip: int) -> float:
    """Rhythm frequency of the controller: first RG half-centre for spinal networks, the
    burst period for the open-loop controller."""
    if "rg" in aux:
        rg = np.asarray(aux["rg"]).reshape(np.asarray(aux["rg"]).shape[0], -1)
        return dominant_frequency(rg[:, 0], ex.sim_cfg.record_dt, skip)
    if ex.cfg["controller"]["arch"] == "openloop":
        return 1.0 / float(theta_full[0])
    return float("nan")


def evaluate_one(ex: Experiment, theta) -> dict:
    """Roll out one free vector and compute everything reported. Returns numpy arrays."""
    theta = jnp.asarray(theta, jnp.float32)[None]
    res, fit, terms = ex.evaluate_jit(theta)
    o = ex.cfg["objective"]
    xr = objectives.xcorr_terms(res.traj, ex.reference, signals=ex.signals,
                                periods=tuple(float(p) for p in ex.periods), n_shifts=o["n_shifts"],
                                skip_s=o["skip_s"], dt=ex.sim_cfg.record_dt)
    _, gp = gait.analyse_trajectory(res.traj, skip_s=o["skip_s"], dt=ex.sim_cfg.record_dt)
    one = lambda tree: jax.tree_util.tree_map(lambda a: np.asarray(a[0]), tree)  # noqa: E731
    return dict(res=one(res), fitness=float(fit[0]), terms={k: float(v[0]) for k, v in terms.items()},
                xcorr=one(xr), gait=one(gp), theta_full=np.asarray(ex.expand(theta)[0]))


def write_outputs(ex: Experiment, ev: dict, out: Path, *, figures: bool = True,
                  video: bool = True, extra: dict | None = None) -> dict:
    """Write summary.json, trajectory.npz, figures and video for an :func:`evaluate_one`
    result; ``extra`` entries are added to the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res, m, xr, gp = ev["res"], ev["res"].metrics, ev["xcorr"], ev["gait"]
    tr = res.traj
    dur = float(m.duration_s)
    skip = int(round(ex.cfg["objective"]["skip_s"] / ex.sim_cfg.record_dt))
    summary = {
        "config": ex.cfg["name"],
        "distance_m": float(m.distance_m),
        "speed_m_s": float(m.distance_m) / dur,
        "fell": bool(m.fell),
        "failed": bool(m.failed),
        "fall_time_s": float(m.fall_time_s),
        "duration_s": dur,
        "period_s": _f(gp.period_s),
        "stride_length_m": _f(gp.stride_length_m),
        "cadence_steps_min": _f(gp.cadence_steps_min),
        "double_support": _f(gp.double_support),
        "step_asymmetry": _f(gp.step_asymmetry),
        "n_strides": int(gp.n_strides),
        "xcorr_period_s": float(xr.period),
        "xcorr_phase_s": float(xr.phase),
        "cpg_frequency_hz": _f(cpg_frequency(ex, res.aux, ev["theta_full"], skip)),
        "xcorr": float(xr.similarity),
        "xcorr_signals": {n: float(v) for n, v in zip(ex.signals, xr.per_signal)},
        "fitness": _f(ev["fitness"]),
        "terms": {k: _f(v) for k, v in ev["terms"].items()},
        "work_pos_j": float(m.work_pos_j),
    }
    np.savez_compressed(
        out / "trajectory.npz", t=tr.t, pelvis_x=tr.pelvis_pos[:, 0], pelvis_z=tr.pelvis_pos[:, 1],
        pelvis_vx=tr.pelvis_vel[:, 0], pelvis_vz=tr.pelvis_vel[:, 1], trunk_angle=tr.trunk_angle,
        joint_names=np.array(JOINT_NAMES), joint_angles=tr.joint_angle,
        muscle_names=np.array(MUSCLE_NAMES), excitation=tr.excitation, activation=tr.activation,
        muscle_force=tr.muscle_force, muscle_power=tr.muscle_power,
        grf_heel=tr.grf_heel, grf_toe=tr.grf_toe, alive=tr.alive, qpos=res.qpos,
        **{f"aux_{k}": np.asarray(v) for k, v in res.aux.items()})
    figs = {}
    if figures:
        t = tr.t
        figs["joint_angles"] = plots.joint_angles(t, tr.joint_angle, tr.alive, ex.reference,
                                                  float(xr.period), float(xr.phase), out / "joint_angles.png")
        figs["ground_forces"] = plots.ground_forces(t, tr.grf_heel, tr.grf_toe, out / "ground_forces.png")
        figs["pelvis"] = plots.pelvis(t, tr.pelvis_pos, tr.pelvis_vel, out / "pelvis.png")
        figs["muscles"] = plots.muscles(t, tr.excitation, tr.activation, out / "muscles.png")
        p = plots.controller_signals(t, res.aux, out / "controller_signals.png",
                                     getattr(ex.ctrl, "cpg_names", None))
        if p is not None:
            figs["controller_signals"] = p
    summary["figures"] = {k: str(Path(v).name) for k, v in figs.items()}
    if video:
        err = render_video(ex.gm.mj_model, res.qpos, ex.sim_cfg.record_dt, out / "video.mp4",
                           fps=ex.cfg["output"]["video_fps"])
        summary["video"] = None if err else "video.mp4"
        if err:
            summary["video_error"] = err
    summary = clean_json({**summary, **(extra or {})})
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    return summary


def clean_json(x):
    """Recursively replace non-finite floats by None (strict JSON)."""
    if isinstance(x, dict):
        return {k: clean_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean_json(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
