"""The thesis's clinical experiments on one gait, re-run by one call (``python -m mjxgait.thesis``).

Each experiment is a shipped config written over the harness-free hybrid gait
(``human_walk_cpg``); ``gait`` replaces that base (:func:`mjxgait.scenario.config.load_config`
``base=``), and every run uses the gait's parameter file unchanged:

- ``balance``: ``human_init`` with the CPGs clamped all the time (theta_MLR = 5): quiet
  standing on the reflexes (§5.5; the thesis's balance controller held about 3 s);
- ``fog``: ``human_fog``, theta_MLR = 5 from 3 to 7 s (§5.3.3);
- ``parkinson``: ``human_parkinson`` over the doses of :data:`DOSES` (§5.3.1), one MLR signal
  at a time, against clinical data (:mod:`mjxgait.output.thesis_report`);
- ``init``: ``human_init``, release at 1.4 s from standing (§5.4).

:func:`run_thesis` returns the ``thesis.json`` document; writing (thesis.md, figures) is in
:mod:`mjxgait.output.thesis_report`.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mjxgait.output import thesis_measures as tm

GAIT_DEFAULT = "human_walk_cpg"
EXPERIMENTS = ("balance", "fog", "parkinson", "init")
#: parkinsonian doses per MLR signal, healthy first (theta_MLR: PF threshold shift, Eq. 2.10;
#: alpha_MLR: PF slope gain, Eq. 2.10; sens_sens: reflex gain of the merge, §5.4)
DOSES = {"theta_mlr": (0.0, 0.25, 0.5, 0.75, 1.0),
         "alpha_mlr": (1.0, 0.9, 0.8, 0.7, 0.6),
         "sens_sens": (1.0, 0.95, 0.9, 0.85, 0.8)}
STALL_M_S = 0.2          # a trailing 1-s mean speed below this counts as stalled
PD_SKIP_S = 4.0          # the dose runs are measured after this (the start transient)


def _switch_times(points, high: float = 5.0) -> tuple[float, float | None]:
    """(first time the schedule reaches ``high``, first later time it leaves it)."""
    pts = [(float(t), float(v)) for t, v in points]
    on = next(t for t, v in pts if v >= high)
    off = next((t for t, v in pts if t > on and v < high), None)
    return on, off


def simulate_on(config: str, gait: str, params: Path, overrides=(), *, out: Path | None = None,
                figures: bool = True, say=None) -> tuple:
    """Run experiment ``config`` over ``gait`` with the parameter file ``params``; returns
    (cfg, ex, ev, summary) and writes the run folder ``out`` (as ``simulate``, no video)."""
    from mjxgait.output.report import evaluate_one, write_outputs
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    cfg = load_config(config, list(overrides), base=gait)
    ex = build_experiment(cfg)
    ev = evaluate_one(ex, ex.spec.load(params), say=say)
    summary = None
    if out is not None:
        summary = write_outputs(ex, ev, out, figures=figures, video=False, say=None,
                                extra={"params_source": str(params), "overrides": list(overrides)})
    return cfg, ex, ev, summary


def _speed_trace(t, px, every: int = 50) -> dict:
    """The trailing 1-s mean speed every ``every`` samples, for the figures (JSON-ready)."""
    v = tm.moving_speed(t, px)[::every]
    return {"t": t[::every].round(3).tolist(),
            "v1": [None if not np.isfinite(x) else round(float(x), 4) for x in v]}


def _traj(ev):
    tr = ev["res"].traj
    return (np.asarray(tr.t, float), np.asarray(tr.pelvis_pos)[:, 0].astype(float),
            np.asarray(tr.alive, bool))


def balance(gait, params, out, say=None) -> dict:
    ov = ["mlr.schedules={theta_mlr = 5.0}"]
    cfg, ex, ev, _ = simulate_on("human_init", gait, params, ov, out=out / "balance", say=say)
    t, px, alive = _traj(ev)
    act = np.asarray(ev["res"].traj.activation)
    return {"config": "human_init", "overrides": ov, "duration_s": cfg.duration_s,
            "fell": not bool(alive.all()), "stood_s": float(t[alive][-1]) if alive.any() else 0.0,
            "pelvis_drift_m": float(px[alive][-1] - px[0]),
            "mean_activation": float(act[alive].mean())}


def fog(gait, params, out, say=None) -> dict:
    cfg, ex, ev, _ = simulate_on("human_fog", gait, params, out=out / "fog", say=say)
    on, off = _switch_times(cfg.mlr.schedules["theta_mlr"])
    t, px, alive = _traj(ev)
    u = np.asarray(ev["res"].traj.excitation)
    aux = ev["res"].aux
    u_cpg = np.asarray(aux["u_cpg"]) if "u_cpg" in aux else None
    fz = (t >= on + 1.5) & (t <= off) & alive
    pre = (t >= on - 2.0) & (t < on) & alive
    d = tm.fog_measures(t, px, alive, t_on=on, t_off=off)
    d.update(config="human_fog", t_on=on, t_off=off, duration_s=cfg.duration_s,
             mean_excitation_before=float(u[pre].mean()) if pre.any() else None,
             mean_excitation_frozen=float(u[fz].mean()) if fz.any() else None,
             mean_cpg_excitation_frozen=(float(u_cpg[fz].mean()) if u_cpg is not None and fz.any()
                                         else None),
             speed_trace=_speed_trace(t, px))
    return d


def gait_row(ev, skip_s: float = PD_SKIP_S) -> dict:
    """The clinical gait measures of one run after ``skip_s``: speed, stride length, cadence,
    double support, stance fraction (mean of the feet), stride-time CV, stalled share."""
    from mjxgait.analysis.gait.summary import summarise_gait
    t, px, alive = _traj(ev)
    dt = float(t[1] - t[0])
    import jax
    batched = jax.tree_util.tree_map(lambda a: np.asarray(a)[None], ev["res"].traj)   # (1, ...)
    g, m = summarise_gait(batched, skip_s=skip_s, dt=dt, with_measures=True, **ev["gait_inputs"])
    st = [s for s in g["stance_fraction"] if s is not None]
    v1 = tm.moving_speed(t, px)
    after = (t >= skip_s) & np.isfinite(v1)
    return {"speed_m_s": tm.window_speed(t, px, alive, skip_s, float(t[-1])),
            "stride_length_m": g["stride_length_m"], "cadence_steps_min": g["cadence_steps_min"],
            "double_support": g["double_support"],
            "stance_fraction": float(np.mean(st)) if st else None,
            "stride_time_cv": tm.stride_time_cv(m.hs, dt, len(t), int(round(skip_s / dt))),
            "stalled_fraction": float(np.mean(v1[after] < STALL_M_S)) if after.any() else None,
            "fell": not bool(alive.all()), "fall_time_s": float(t[alive][-1]) if alive.any() else 0.0}


def parkinson(gait, params, out, doses=None, say=None, progress=None) -> dict:
    doses = DOSES if doses is None else doses
    rows, healthy, duration = [], None, None
    for sig, values in doses.items():
        for v in values:
            is_healthy = v == {"theta_mlr": 0.0, "alpha_mlr": 1.0, "sens_sens": 1.0}[sig]
            if is_healthy and healthy is not None:
                rows.append(dict(healthy, signal=sig, dose=v))
                continue
            ov = [f"mlr.schedules={{{sig} = {v}}}"]
            t0 = time.perf_counter()
            cfg, ex, ev, _ = simulate_on("human_parkinson", gait, params, ov, out=None, say=None)
            duration = cfg.duration_s
            row = dict(gait_row(ev), signal=sig, dose=v, overrides=ov,
                       wall_s=round(time.perf_counter() - t0, 1))
            if is_healthy:
                healthy = {k: x for k, x in row.items() if k not in ("signal", "dose")}
            rows.append(row)
            if progress:
                progress(f"parkinson {sig} = {v:g}: speed {row['speed_m_s']}, stride "
                         f"{row['stride_length_m']}, cadence {row['cadence_steps_min']}")
    return {"config": "human_parkinson", "duration_s": duration,
            "skip_s": PD_SKIP_S, "rows": rows, "healthy": healthy,
            "monotonic": monotonic_table(rows, doses)}


MEASURES = ("speed_m_s", "stride_length_m", "cadence_steps_min", "double_support",
            "stance_fraction", "stride_time_cv")


def monotonic_table(rows, doses) -> dict:
    """{signal: {measure: "increasing" | "decreasing" | "constant" | None}} over the doses
    (None: not monotonic); also ``steady``: no dose fell or stalled."""
    out = {}
    for sig in doses:
        rs = [r for r in rows if r["signal"] == sig]
        d = {m: tm.is_monotonic([r[m] for r in rs]) for m in MEASURES}
        d["steady"] = all(not r["fell"] and (r["stalled_fraction"] or 0.0) == 0.0 for r in rs)
        out[sig] = d
    return out


def init(gait, params, out, say=None) -> dict:
    cfg, ex, ev, _ = simulate_on("human_init", gait, params, out=out / "init", say=say)
    _, t_rel = _switch_times(cfg.mlr.schedules["theta_mlr"])     # clamped from 0 to the release
    t, px, alive = _traj(ev)
    d = tm.init_measures(t, px, alive, t_release=t_rel)
    d.update(config="human_init", t_release=t_rel, duration_s=cfg.duration_s,
             speed_trace=_speed_trace(t, px))
    return d


RUNNERS = {"balance": balance, "fog": fog, "parkinson": parkinson, "init": init}


def run_thesis(gait: str = GAIT_DEFAULT, params: Path | None = None, out: Path = Path("thesis"),
               experiments=EXPERIMENTS, progress=None, *, code_version: str | None = None) -> dict:
    """Every experiment of ``experiments`` on ``gait`` (parameters: ``params``, default the
    gait's shipped file); ``progress(msg)`` gets a line per experiment; ``code_version`` is
    recorded (the shells pass :func:`mjxgait.cli.provenance.code_version`). Returns thesis.json."""
    from mjxgait.core.resources import sweeps_dir
    from mjxgait.core.versions import installed_versions
    params = Path(params) if params is not None else Path(sweeps_dir()) / "params" / f"{gait}.json"
    say = progress or (lambda msg: None)
    doc = {"gait": gait, "params": str(params), "experiments": {}, "wall_s": {},
           "code_version": code_version, "versions": installed_versions()}
    for name in experiments:
        say(f"{name} ...")
        t0 = time.perf_counter()
        kw = {"progress": say} if name == "parkinson" else {}
        doc["experiments"][name] = RUNNERS[name](gait, params, Path(out), **kw)
        doc["wall_s"][name] = round(time.perf_counter() - t0, 1)
        say(f"{name}: done in {doc['wall_s'][name]:.0f} s")
    return doc
