"""Evaluate ONE parameter set in full and write what a person looks at: ``summary.json``
(SPEC contract of ``simulate``), ``trajectory.npz``, figures and a video, and the one-line
verdict of a run (:func:`verdict`: walks or falls, how many acceptance bands pass).

In ``summary.json`` each acceptance band of ``gait.acceptance`` names its value after what
it measures (``{"speed_m_s": 1.2, "band": [1.0, 1.5], "result": "pass", "pass": true}``,
``no_fall``: ``{"fell": false, "required": false, ...}``); a band the run cannot measure
(no stride in a short run) has ``"result": "not measurable"`` and ``"pass": null``.
A measured band also has ``clearance``, its distance inside the band (negative: outside) as a
share of the band's scale, and ``near_edge`` (a pass by less than 2 % of the scale:
:data:`mjxgait.analysis.gait.summary.EDGE_MARGIN`). ``summary["bands"]`` lists the band
names by result, and those near an edge. Every gait number of the summary
(``period_s``, ``cadence_steps_min``, ``stride_length_m``, ``double_support``,
``step_asymmetry``, ``n_strides`` (right foot) and the ``gait`` object) comes from the one
event system, :mod:`mjxgait.analysis.gait.events`. ``reference`` records the human
reference the run was scored against: its ``path`` and ``sha256``.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.analysis import objectives
from mjxgait.analysis.gait import summary as gait_summary
from mjxgait.output import plots
from mjxgait.output import plots_gait
from mjxgait.scenario.experiment import Experiment
from mjxgait.analysis.rhythm import constant_segments, dominant_frequency, segment_frequencies, upward_crossings
from mjxgait.output.render import render_video
from mjxgait.core.resources import model_record
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES


def rg_signal(ctrl, aux: dict) -> np.ndarray | None:
    """Right-leg first CPG (the hip CPG in every architecture): flexor minus extensor
    half-centre output (T,) from the controller's ``rhythm_signal`` hook, or None without
    an RG."""
    fe = ctrl.rhythm_signal(aux)                         # (T, 2 [F, E]) or None
    return None if fe is None else fe[:, 0] - fe[:, 1]


def segment_summary(ex: Experiment, ev: dict, *, settle_s: float = 3.0) -> list[dict] | None:
    """Per sigma_s segment of a run with a piecewise-constant sigma_s schedule (§5.1.2,
    §5.2.2): t0, t1, sigma_s, Eq. 5.1 frequency (single-joint Eq. 2.7 RG only, else None),
    RG frequency (upward crossings of right hip-CPG F - E, and its FFT peak), right hip
    angle frequency (FFT), pelvis progress and mean speeds. Frequencies and the settled
    speed use the segment after ``settle_s``. None without a sigma_s schedule."""
    res = ev["res"]
    aux, tr = res.aux, res.traj
    rg = rg_signal(ex.ctrl, aux)
    if "sigma_s" not in aux or rg is None:
        return None
    t = np.asarray(tr.t, np.float64)
    segs = constant_segments(t, np.asarray(aux["sigma_s"]))
    if not segs:
        return None
    alive = np.asarray(tr.alive, bool)
    hip = np.asarray(tr.joint_angle)[:, 0]
    f_rg = segment_frequencies(t, rg, segs, settle_s=settle_s, mask=alive)
    f_rg_fft = segment_frequencies(t, rg, segs, settle_s=settle_s, method="fft", mask=alive)
    f_hip = segment_frequencies(t, hip, segs, settle_s=settle_s, method="fft", mask=alive)
    px, vx = np.asarray(tr.pelvis_pos)[:, 0], np.asarray(tr.pelvis_vel)[:, 0]
    out = []
    for k, (t0, t1, sig) in enumerate(segs):
        seg = (t > t0) & (t <= t1 + 1e-9) & alive
        settled = seg & (t > t0 + settle_s)
        i = np.nonzero(seg)[0]
        prog = float(px[i[-1]] - (px[i[0] - 1] if i[0] > 0 else px[0])) if len(i) else float("nan")
        out.append(dict(
            t0=t0, t1=t1, sigma_s=sig, f_eq51_hz=ex.ctrl.rhythm_law(sig),
            f_rg_hz=f_rg[k], f_rg_fft_hz=f_rg_fft[k], f_hip_hz=f_hip[k],
            progress_m=prog,
            mean_speed_m_s=float(np.mean(vx[seg])) if seg.any() else float("nan"),
            mean_speed_settled_m_s=float(np.mean(vx[settled])) if settled.any() else float("nan"),
            settle_s=settle_s))
    return out


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def cpg_frequency(ex: Experiment, aux: dict, theta_full: np.ndarray, skip: int) -> float:
    """Rhythm frequency [Hz] of the controller: the dominant frequency of the right-leg
    first RG flexor half-centre (``rhythm_signal``) for networks, else the one the
    parameters fix (``rhythm_frequency``, e.g. the open-loop burst rate), else NaN."""
    fe = ex.ctrl.rhythm_signal(aux)
    if fe is not None:
        return dominant_frequency(fe[:, 0], ex.sim_cfg.record_dt, skip)
    f = ex.ctrl.rhythm_frequency(theta_full)
    return float("nan") if f is None else f


def evaluate_one(ex: Experiment, theta, say=None, *, compile_step=None) -> dict:
    """Roll out one free vector ``theta (n_free,)`` and compute everything reported. Returns
    numpy arrays. ``say(msg)``: reports simulating / scoring (default silent).
    ``compile_step(key, jitted, *args) -> compiled``: compiles the rollout apart from the run
    (the shells' :func:`mjxgait.cli.program_cache.rollout_compiler`: compile lines and the
    program cache); None: compiled on its first call."""
    theta = jnp.asarray(theta, jnp.float32)[None]
    say = say or (lambda msg: None)
    fn = ex.evaluate_jit
    if compile_step is not None:                 # compile apart from the run, to say where the time goes
        fn = compile_step(f"the {ex.cfg.controller.arch} rollout of {ex.cfg.name} "
                          f"({ex.cfg.duration_s:g} s)", fn, theta)
    t0 = time.perf_counter()
    say(f"simulating {ex.cfg.duration_s:g} s ...")
    res, fit, terms = jax.block_until_ready(fn(theta))
    say(f"simulating {ex.cfg.duration_s:g} s: done in {time.perf_counter() - t0:.3g} s")
    say("scoring (gait events, cross-correlation with the reference)")
    o = ex.cfg.objective
    xr = objectives.xcorr_terms(res.traj, ex.reference, signals=ex.signals,
                                periods=tuple(float(p) for p in ex.periods), n_shifts=o.n_shifts,
                                skip_s=o.skip_s, dt=ex.sim_cfg.record_dt)
    # the chatter-proof gait measures (mjxgait issue 12): summary["gait"] and its top-level numbers
    gait_inputs = gait_kw(ex)
    gsum, gm = gait_summary.summarise_gait(res.traj, skip_s=o.skip_s, dt=ex.sim_cfg.record_dt,
                                           with_measures=True, **gait_inputs)
    one = lambda tree: jax.tree_util.tree_map(lambda a: np.asarray(a[0]), tree)  # noqa: E731
    return dict(res=one(res), fitness=float(fit[0]), terms={k: float(v[0]) for k, v in terms.items()},
                xcorr=one(xr), theta_full=np.asarray(ex.expand(theta)[0]),
                gait_summary=gsum, gait_measures=gm, gait_inputs=gait_inputs)


def gait_kw(ex: Experiment) -> dict:
    """What :func:`mjxgait.analysis.gait.summary.summarise_gait` needs from the experiment:
    its human reference ``ref`` and the model's facts, ``leg_length`` [m] and ``body_mass`` [kg]."""
    return dict(ref=ex.reference, leg_length=gait_summary.leg_length_m(ex.gm.mj_model),
                body_mass=ex.gm.body_weight / 9.81)


def write_outputs(ex: Experiment, ev: dict, out: Path, *, figures: bool = True,
                  video: bool = True, extra: dict | None = None, say=None) -> dict:
    """Write summary.json, trajectory.npz, figures and video for an :func:`evaluate_one`
    result; ``extra`` entries are added to the summary; ``say`` reports the steps. The
    summary records the run's ``model`` (:func:`mjxgait.core.resources.model_record`: the
    name of a ``models/`` model, or the XML file's absolute path), which ``export`` uses."""
    say = say or (lambda msg: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res, m, xr, g = ev["res"], ev["res"].metrics, ev["xcorr"], dict(ev["gait_summary"])
    tr = res.traj
    dur = float(m.duration_s)
    skip = int(round(ex.cfg.objective.skip_s / ex.sim_cfg.record_dt))
    g["acceptance"] = named_bands(g["acceptance"])
    summary = {
        "config": ex.cfg.name,
        "model": model_record(ex.cfg.model),      # what export uses (mjxgait.output.export.run_model)
        "distance_m": float(m.distance_m),
        "speed_m_s": float(m.distance_m) / dur,
        "fell": bool(m.fell),
        "failed": bool(m.failed),
        "fall_time_s": float(m.fall_time_s),
        "duration_s": dur,
        "period_s": g["period_s"],
        "stride_length_m": g["stride_length_m"],
        "cadence_steps_min": g["cadence_steps_min"],
        "double_support": g["double_support"],
        "step_asymmetry": g["step_asymmetry"],
        "n_strides": g["n_strides"][0],
        "xcorr_period_s": float(xr.period),
        "xcorr_phase_s": float(xr.phase),
        "cpg_frequency_hz": _f(cpg_frequency(ex, res.aux, ev["theta_full"], skip)),
        "xcorr": float(xr.similarity),
        "xcorr_signals": {n: float(v) for n, v in zip(ex.signals, xr.per_signal)},
        "fitness": _f(ev["fitness"]),
        "terms": {k: _f(v) for k, v in ev["terms"].items()},
        "work_pos_j": float(m.work_pos_j),
        "gait": g,
        "bands": band_results(g["acceptance"]),
        "reference": {"path": ex.reference.path, "sha256": ex.reference.sha256},
    }
    if getattr(ex.cfg.sim, "scone_measure", ""):       # SCONE's objective (issue 23)
        from mjxgait.analysis import scone_measure
        summary["scone"] = scone_measure.from_rollout(ex, res)
    np.savez_compressed(
        out / "trajectory.npz", t=tr.t, pelvis_x=tr.pelvis_pos[:, 0], pelvis_z=tr.pelvis_pos[:, 1],
        pelvis_vx=tr.pelvis_vel[:, 0], pelvis_vz=tr.pelvis_vel[:, 1], trunk_angle=tr.trunk_angle,
        joint_names=np.array(JOINT_NAMES), joint_angles=tr.joint_angle,
        muscle_names=np.array(MUSCLE_NAMES), excitation=tr.excitation, activation=tr.activation,
        muscle_force=tr.muscle_force, muscle_power=tr.muscle_power,
        grf_heel=tr.grf_heel, grf_toe=tr.grf_toe, alive=tr.alive, qpos=res.qpos,
        **{f"aux_{k}": np.asarray(v) for k, v in res.aux.items()})
    segments = segment_summary(ex, ev)
    if segments is not None:
        summary["segments"] = segments
        summary["segments_method"] = (
            "segments = runs of constant recorded sigma_s; f_rg_hz: upward median crossings "
            "(hysteresis 0.3 sd) of the right hip-CPG RG flexor minus extensor output, "
            "f_rg_fft_hz / f_hip_hz: Hann-windowed FFT peak of the same RG signal / the right "
            "hip angle, all after settle_s; f_eq51_hz = sqrt((sigma_s - 3.5) / 198.5) (Eq. 5.1, "
            "single-joint Eq. 2.7 RG only); progress_m: pelvis x gained in the segment; "
            "mean_speed*_m_s: mean pelvis vx over the segment / after settle_s")
    figs = {}
    if figures:
        say(f"figures -> {out}")
        t = tr.t
        figs["joint_angles_time"] = plots.joint_angles(t, tr.joint_angle, tr.alive, ex.reference,
                                                       float(xr.period), float(xr.phase),
                                                       out / "joint_angles_time.png")
        figs["ground_forces"] = plots.ground_forces(t, tr.grf_heel, tr.grf_toe, out / "ground_forces.png")
        figs["pelvis"] = plots.pelvis(t, tr.pelvis_pos, tr.pelvis_vel, out / "pelvis.png",
                                      segments=segments)
        figs.update(plots_gait.gait_figures(tr, ev["gait_measures"], ex.reference, out,
                                            skip_s=ex.cfg.objective.skip_s))
        figs["muscles_time"] = plots.muscles(t, tr.excitation, tr.activation, out / "muscles_time.png")
        # joint_angles.png, muscles.png: per gait cycle, the strides of the gait events
        figs.update(plots_gait.cycle_figures(tr, ev["gait_measures"], ex.reference, out,
                                             skip_s=ex.cfg.objective.skip_s))
        p = plots.controller_signals(t, res.aux, out / "controller_signals.png",
                                     ex.ctrl.signal_names or None)
        if p is not None:
            figs["controller_signals"] = p
        rg = rg_signal(ex.ctrl, res.aux)
        if rg is not None:
            rgr = ex.ctrl.rhythm_signal(res.aux)             # (T, 2 [F, E])
            ja = np.asarray(tr.joint_angle)[:, 0]
            marks = [s["t0"] for s in segments[1:]] if segments else []
            figs["phase_diagrams"] = plots.phase_diagrams(
                t, ja, np.gradient(ja, ex.sim_cfg.record_dt), rgr[:, 0], rgr[:, 1], tr.alive,
                out / "phase_diagrams.png", marks=marks,
                cpg_name=(ex.ctrl.signal_names or ("hip",))[0])
        if segments:
            tc = upward_crossings(rg, ex.sim_cfg.record_dt, t0=float(t[0]))
            figs["segment_frequencies"] = plots.segment_frequencies(
                t, np.asarray(res.aux["sigma_s"]), tc, segments, out / "segment_frequencies.png")
    summary["figures"] = {k: str(Path(v).name) for k, v in figs.items()}
    if video:
        say("video (rendering every frame on the CPU; --no-video skips it) ...")
        err = render_video(ex.gm.mj_model, res.qpos, ex.sim_cfg.record_dt, out / "video.mp4",
                           fps=ex.cfg.output.video_fps, quality=ex.cfg.output.video_quality)
        summary["video"] = None if err else "video.mp4"
        if err:
            summary["video_error"] = err
    summary = clean_json({**summary, **(extra or {})})
    summary["verdict"] = verdict(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    return summary


def named_bands(acc: dict) -> dict:
    """An :func:`mjxgait.analysis.gait.summary.acceptance` dict -> its ``summary.json`` form (module
    docstring): each value keyed by its measure, ``result`` pass / fail / not measurable
    (a value of None, e.g. no stride; a per-foot list with a failing foot fails), ``pass``
    None when not measurable. ``all_pass`` is kept."""
    out = {}
    for name, item in acc.items():
        if not isinstance(item, dict):
            out[name] = item
            continue
        if name == "no_fall":
            out[name] = {"fell": item["value"], "required": False,
                         "result": "pass" if item["pass"] else "fail", "pass": bool(item["pass"])}
            continue
        key = gait_summary.BANDS[name][0] if name in gait_summary.BANDS else "value"
        v, (lo, hi) = item["value"], item["band"]
        vals = v if isinstance(v, list) else [v]
        outside = any(x is not None and ((lo is not None and x < lo) or (hi is not None and x > hi))
                      for x in vals)
        unknown = not vals or any(x is None for x in vals)
        result = "fail" if outside else "not measurable" if unknown else "pass"
        out[name] = {key: v, "band": [lo, hi], "result": result,
                     "pass": None if result == "not measurable" else result == "pass"}
        c = gait_summary.clearance(v, (lo, hi))
        if c is not None:
            out[name]["clearance"] = round(c, 4)
            out[name]["near_edge"] = result == "pass" and c < gait_summary.EDGE_MARGIN
    return out


def band_results(named: dict) -> dict:
    """{"pass": [...], "fail": [...], "not_measurable": [...], "near_edge": [...]} band names
    of :func:`named_bands`; ``near_edge`` are the passing bands inside their band by less than
    :data:`mjxgait.analysis.gait.summary.EDGE_MARGIN` of its scale (a pass another CPU may not
    reproduce)."""
    res = {"pass": [], "fail": [], "not_measurable": [], "near_edge": []}
    for name, item in named.items():
        if isinstance(item, dict):
            res[item["result"].replace(" ", "_")].append(name)
            if item.get("near_edge"):
                res["near_edge"].append(name)
    return res


def verdict(summary: dict, *, max_names: int = 6) -> str:
    """One line on a run's ``summary`` (as :func:`write_outputs` writes it): ``walks 20 s
    (27.1 m, 1.36 m/s), 13 of 26 bands pass (failing: knee_lr_flexion, corr_ankle, ...)``,
    ``falls at 2.6 s of 20 s, ...``, ``stands 20 s without walking (0.05 m), ...`` (under
    0.1 m and 0.2 m/s) or ``fails: non-finite state``; bands the run cannot measure are
    counted apart."""
    dur, dist = summary["duration_s"], summary.get("distance_m")
    if summary.get("failed") or dist is None:
        head = "fails: non-finite state (the simulation blew up)"
    elif summary.get("fell"):
        head = f"falls at {summary['fall_time_s']:.3g} s of {dur:g} s"
    elif abs(dist) < max(0.1, 0.2 * dur):           # under 0.1 m and 0.2 m/s: not walking
        head = f"stands {dur:g} s without walking ({dist:.2g} m)"
    else:
        head = (f"{'walks' if dist > 0 else 'walks backwards'} {dur:g} s "
                f"({dist:.3g} m, {summary['speed_m_s']:.3g} m/s)")
    b = summary.get("bands")
    if not b:
        return head
    n = sum(len(b[k]) for k in ("pass", "fail", "not_measurable"))
    text = f"{head}, {len(b['pass'])} of {n} bands pass"
    if b.get("near_edge"):
        text += f" ({len(b['near_edge'])} near an edge: {', '.join(b['near_edge'][:max_names])})"
    if b["not_measurable"]:
        text += f", {len(b['not_measurable'])} not measurable"
    if b["fail"]:
        more = ", ..." if len(b["fail"]) > max_names else ""
        text += f" (failing: {', '.join(b['fail'][:max_names])}{more})"
    return text


def clean_json(x):
    """Recursively replace non-finite floats by None (strict JSON)."""
    if isinstance(x, dict):
        return {k: clean_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean_json(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
