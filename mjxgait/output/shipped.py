"""The numbers a shipped parameter file claims, and a re-simulation that checks them.

Every file in ``sweeps/params/`` carries ``meta.check``: the config it belongs to and, from a
re-simulation under the locked versions (``constraints.txt``), whether it falls, the
distance and speed [m, m/s], the foot load [body weights], each foot's stance fraction, the
cadence [steps/min] and the names of the gait acceptance bands that pass. It also carries
``meta.versions`` (jax, jaxlib, mujoco, mujoco-mjx of that re-simulation).
:func:`measure` re-simulates a file exactly as ``python -m mjxgait.simulate`` does
(:func:`mjxgait.output.report.evaluate_one`), :func:`compare` lists every claim the
re-simulation does not reproduce, and :func:`record` rewrites the block
(``scripts/record_shipped.py``). CI runs the comparison for every shipped file
(``tests/test_shipped_params.py``), so drift of the numbers shows instead of hiding in a
file's prose.

A claim must hold on another machine, where XLA's CPU code rounds differently and a chaotic
gait's values move. So :func:`record` first measures the **start jitter** (:func:`jitter`):
:data:`JITTER_RUNS` re-simulations whose start state (every qpos and qvel) differs by up to
:data:`JITTER_EPS`. A band is claimed (``bands_pass``) only when it clears its edge by
:data:`mjxgait.analysis.gait.summary.EDGE_MARGIN` of its scale in the plain run and in every
jittered run; bands that pass but do not are listed as ``bands_near_edge``. Each number's
tolerance (``tolerance``) is the larger of :data:`TOLERANCE` (at least :data:`FLOOR`) and
1.5 x its largest jittered deviation, and a file whose distance or cadence spreads by more than :data:`MAX_SPREAD` over
the jittered runs is not one gait (:func:`spread_defects`; such files are not shipped).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

#: allowed |recorded - measured|: relative for speed, distance and cadence, absolute for
#: the fractions. A re-simulation under the same versions on another x86 CPU reproduced the
#: shipped gaits to well inside these; a version change that moved human_walk_cpg's
#: cadence by 3 % (110.8 -> 114.1 steps/min) fails them.
TOLERANCE = {"distance_m": 0.02, "speed_m_s": 0.02, "cadence_steps_min": 0.01,
             "foot_load_bw": 0.02, "stance_fraction": 0.01}
RELATIVE = ("distance_m", "speed_m_s", "cadence_steps_min")
#: the smallest tolerance :func:`claims` gives a relative number (a standing body's few
#: millimetres would otherwise get a tolerance of micrometres): 1 cm, 1 mm/s, 0.5 steps/min
FLOOR = {"distance_m": 0.01, "speed_m_s": 0.001, "cadence_steps_min": 0.5}
#: the start-jitter protocol: runs, and the largest change of each start coordinate [m, rad, m/s, rad/s]
JITTER_RUNS, JITTER_EPS = 10, 1e-6
#: the largest (max - min) / |plain run| of distance and cadence over the jittered runs that
#: a shipped gait may have
MAX_SPREAD = 0.05
#: a number's tolerance is at least this multiple of its largest jittered deviation: 10 runs
#: sample the spread, another CPU's rounding is one more draw from it
JITTER_FACTOR = 1.5


def check_config_name(path: Path) -> str:
    """The config a shipped file belongs to: ``meta.check.config``, else its file name."""
    doc = json.loads(Path(path).read_text())
    return (doc.get("meta", {}).get("check") or {}).get("config") or Path(path).stem


def measure(path: Path, *, config: str | None = None, say=None, ex=None) -> dict:
    """Re-simulate parameter file ``path`` on its config (full duration, as ``simulate``)
    and return the checked numbers (see the module docstring), with ``band_values``
    {band: value} of the measured bands. ``ex``: the config's Experiment, to share its
    compiled rollout between files of one config."""
    from mjxgait.analysis.gait import summary as gait_summary
    from mjxgait.core.versions import installed_versions
    from mjxgait.output.report import evaluate_one
    ex = ex or experiment(config or check_config_name(path))
    cfg = ex.cfg
    ev = evaluate_one(ex, ex.spec.load(Path(path)), say=say)
    m, g = ev["res"].metrics, ev["gait_summary"]
    acc = {k: v for k, v in g["acceptance"].items() if isinstance(v, dict)}
    dur = float(m.duration_s)
    return {
        "config": cfg.name, "duration_s": dur, "fell": bool(m.fell),
        "fall_time_s": round(float(m.fall_time_s), 3),
        "distance_m": round(float(m.distance_m), 4), "speed_m_s": round(float(m.distance_m) / dur, 4),
        "foot_load_bw": g["foot_load_bw"], "stance_fraction": g["stance_fraction"],
        "cadence_steps_min": g["cadence_steps_min"],
        "bands_pass": sorted(k for k, v in acc.items() if v["pass"]),
        "bands_total": len(acc),
        "band_values": {k: v["value"] for k, v in acc.items() if k in gait_summary.BANDS},
        "versions": installed_versions(),
    }


def experiment(config: str):
    """The Experiment of config ``config`` (a name or path), to share one compiled rollout
    between the files of that config (``ex=`` of :func:`measure`, :func:`jitter`, :func:`record`)."""
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    return build_experiment(load_config(config))


def jitter(path: Path, *, config: str | None = None, runs: int = JITTER_RUNS, eps: float = JITTER_EPS,
           seed: int = 0, ex=None) -> list[dict]:
    """Re-simulate parameter file ``path`` from ``runs`` start states, each the config's start
    with every qpos and qvel moved by U(-eps, eps) (then a forward pass), all in one batch.
    Returns one dict per run: ``fell``, ``fall_time_s``, ``distance_m``, the :data:`TOLERANCE`
    numbers and ``bands`` {band: value} of every acceptance band (:mod:`mjxgait.analysis.gait.summary`)."""
    import jax
    import jax.numpy as jnp
    from mjxgait.analysis.gait import summary as gait_summary
    from mjxgait.body import sim
    from mjxgait.output.report import gait_kw
    ex = ex or experiment(config or check_config_name(path))
    gm, cfg = ex.gm, ex.sim_cfg
    P = ex.expand(jnp.asarray(ex.spec.load(Path(path)), jnp.float32)[None])[0]
    starts = jitter_starts(ex, runs=runs, eps=eps, seed=seed)
    res = jax.block_until_ready(jax.jit(jax.vmap(
        lambda d: sim.rollout(gm, ex.ctrl, cfg, P, data0=d)))(starts))
    m, dur, kw = res.metrics, float(cfg.duration_s), gait_kw(ex)
    out = []
    for i in range(runs):
        g = gait_summary.summarise_gait(res.traj, skip_s=ex.cfg.objective.skip_s, dt=cfg.record_dt,
                                        index=i, **kw)
        dist = float(m.distance_m[i])
        out.append({"fell": bool(m.fell[i]), "fall_time_s": round(float(m.fall_time_s[i]), 3),
                    "distance_m": round(dist, 4), "speed_m_s": round(dist / dur, 4),
                    **{k: g[k] for k in ("foot_load_bw", "stance_fraction", "cadence_steps_min")},
                    "bands": {b: v["value"] for b, v in g["acceptance"].items()
                              if isinstance(v, dict) and b in gait_summary.BANDS}})
    return out


def jitter_starts(ex, *, runs: int = JITTER_RUNS, eps: float = JITTER_EPS, seed: int = 0):
    """``runs`` start states (a batched ``mjx.Data``): the config's start
    (:func:`mjxgait.body.sim.initial_data`) with every qpos [m, rad] and qvel [m/s, rad/s]
    moved by U(-eps, eps), made consistent by a forward pass. Deterministic in ``seed``."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx
    from mjxgait.body import sim
    gm = ex.gm
    d0 = sim.initial_data(gm, ex.sim_cfg)
    rng = np.random.default_rng(seed)
    dq = jnp.asarray(rng.uniform(-eps, eps, (runs, gm.mj_model.nq)), d0.qpos.dtype)
    dv = jnp.asarray(rng.uniform(-eps, eps, (runs, gm.mj_model.nv)), d0.qvel.dtype)
    return jax.jit(jax.vmap(lambda a, b: mjx.forward(gm.mjx_model, d0.replace(
        qpos=d0.qpos + a, qvel=d0.qvel + b))))(dq, dv)


def _flat(v) -> list:
    return [None if x is None else float(x) for x in (v if isinstance(v, (list, tuple)) else [v])]


def _size(v) -> float:
    """The largest |value| of a number or per-foot list (0 when none is measured)."""
    return max((abs(x) for x in _flat(v) if x is not None), default=0.0)


def default_tolerance(key: str, value) -> float:
    """The fixed tolerance of number ``key`` recorded as ``value``: :data:`TOLERANCE`, of
    ``|value|`` for the :data:`RELATIVE` ones."""
    return TOLERANCE[key] * (_size(value) if key in RELATIVE else 1.0)


def spread(plain: dict, runs: list[dict], key: str) -> float | None:
    """(max - min) / |plain| of ``key`` over the plain run and the jittered ``runs`` (every
    foot of a per-foot value); None where a value is missing or the plain value is 0."""
    vals = _flat(plain[key]) + [x for r in runs for x in _flat(r[key])]
    if any(x is None for x in vals) or not _size(plain[key]):
        return None
    return (max(vals) - min(vals)) / _size(plain[key])


def spread_defects(plain: dict, runs: list[dict]) -> list[str]:
    """Why a gait is not one gait under start jitter: a fall in some runs only, or a distance
    or cadence spread over :data:`MAX_SPREAD`; [] when it is."""
    bad = []
    falls = sum(r["fell"] for r in runs)
    if falls and falls < len(runs) or bool(falls) != plain["fell"]:
        bad.append(f"falls in {falls} of {len(runs)} jittered runs (plain run: fell={plain['fell']})")
    for k in ("distance_m", "cadence_steps_min"):
        sp = spread(plain, runs, k)
        if sp is not None and sp > MAX_SPREAD:
            vals = [r[k] for r in runs]
            bad.append(f"{k} spreads by {100 * sp:.1f} % (> {100 * MAX_SPREAD:g} %): plain {plain[k]}, "
                       f"jittered {min(vals)} .. {max(vals)}")
    return bad


def claims(plain: dict, runs: list[dict]) -> tuple[list[str], list[str], dict]:
    """``(bands_pass, bands_near_edge, tolerance)`` from the plain run's :func:`measure` and its
    :func:`jitter` runs: the bands clearing their edge by EDGE_MARGIN in every run, those that
    pass in the plain run without that, and each number's absolute tolerance (module docstring)."""
    from mjxgait.analysis.gait.summary import BANDS, EDGE_MARGIN, clearance
    claimed, near = [], []
    for b in plain["bands_pass"]:
        if b not in BANDS:                       # no_fall: claimed when no run falls
            (near if any(r["fell"] for r in runs) else claimed).append(b)
            continue
        band = BANDS[b][1]
        cs = [clearance(plain["band_values"][b], band)] + [clearance(r["bands"].get(b), band) for r in runs]
        (claimed if all(c is not None and c >= EDGE_MARGIN for c in cs) else near).append(b)
    tol = {}
    for k in TOLERANCE:
        base = max(default_tolerance(k, plain[k]), FLOOR.get(k, 0.0))
        devs = [abs(a - b) for r in runs for a, b in zip(_flat(r[k]), _flat(plain[k]))
                if a is not None and b is not None]
        tol[k] = round(max(base, JITTER_FACTOR * max(devs, default=0.0)), 4)
    return sorted(claimed), sorted(near), tol


def _differs(key: str, rec, got, tol: float | None = None) -> bool:
    if rec is None or got is None:
        return (rec is None) != (got is None)
    if isinstance(rec, (list, tuple)):
        return len(rec) != len(got) or any(_differs(key, a, b, tol) for a, b in zip(rec, got))
    rec, got = float(rec), float(got)
    if not (math.isfinite(rec) and math.isfinite(got)):
        return math.isfinite(rec) != math.isfinite(got)
    return abs(rec - got) > (default_tolerance(key, rec) if tol is None else tol)


def compare(recorded: dict, measured: dict) -> list[str]:
    """Every claim of ``recorded`` (a ``meta.check`` block) that ``measured`` does not
    reproduce, one readable line each; [] when all hold."""
    bad = []
    if recorded.get("duration_s") != measured["duration_s"]:
        bad.append(f"duration_s: recorded {recorded.get('duration_s')}, ran {measured['duration_s']}")
    if bool(recorded.get("fell")) != measured["fell"]:
        bad.append(f"fell: recorded {recorded.get('fell')}, re-simulated {measured['fell']} "
                   f"(at {measured['fall_time_s']} s)")
    tols = recorded.get("tolerance", {})
    for k in TOLERANCE:
        if k in recorded and _differs(k, recorded[k], measured[k], tols.get(k)):
            bad.append(f"{k}: recorded {recorded[k]}, re-simulated {measured[k]}"
                       + (f" (tolerance {tols[k]})" if k in tols else ""))
    lost = sorted(set(recorded.get("bands_pass", ())) - set(measured["bands_pass"]))
    if lost:
        bad.append(f"bands claimed but failing now: {', '.join(lost)}")
    return bad


def record(path: Path, *, config: str | None = None, say=None, runs: int = JITTER_RUNS,
           ex=None) -> dict:
    """Re-simulate ``path`` plainly and from ``runs`` jittered starts (:func:`jitter`) and
    write ``meta.check`` (with the claimed bands, those near an edge, the tolerances, the
    jitter's spread and ``defects``, :func:`spread_defects`) and ``meta.versions`` into it
    (other entries kept). Returns the block."""
    path = Path(path)
    ex = ex or experiment(config or check_config_name(path))
    plain = measure(path, config=config, say=say, ex=ex)
    return write_check(path, check_block(plain, jitter(path, runs=runs, ex=ex)))


def check_block(plain: dict, runs: list[dict]) -> dict:
    """The ``meta.check`` block (with ``versions``) of a plain run's :func:`measure` and its
    :func:`jitter` runs: claims, near-edge bands, tolerances, jitter summary and defects."""
    block = {k: v for k, v in plain.items() if k != "band_values"}
    block["bands_pass"], block["bands_near_edge"], block["tolerance"] = claims(plain, runs)
    block["defects"] = spread_defects(plain, runs)
    block["jitter"] = {
        "runs": len(runs), "eps": JITTER_EPS, "fell_runs": sum(r["fell"] for r in runs),
        "distance_m": [min(r["distance_m"] for r in runs), max(r["distance_m"] for r in runs)],
        "spread": {k: None if (sp := spread(plain, runs, k)) is None else round(sp, 4)
                   for k in ("distance_m", "cadence_steps_min")}}
    return block


def write_check(path: Path, block: dict) -> dict:
    """Write a :func:`check_block` into parameter file ``path`` as ``meta.check`` and
    ``meta.versions`` (other entries kept); returns the block without ``versions``."""
    path = Path(path)
    doc = json.loads(path.read_text())
    block = dict(block)
    meta = doc.setdefault("meta", {})
    meta["versions"] = block.pop("versions")
    meta["check"] = block
    path.write_text(json.dumps(doc, indent=1))
    return block
