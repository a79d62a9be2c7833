"""``mjxgait.run_sweep``: the sweep of ``python -m mjxgait.sweep`` as one call.

CMA-ES on the config's search fitness (:func:`mjxgait.scenario.runs.search`), the optional
gradient refinement of its best (:func:`mjxgait.scenario.runs.maybe_refine`), the full
re-evaluation of the final choice (:func:`mjxgait.output.report.evaluate_one`) and, with an
``out`` folder, the run folder: ``config.toml``, ``history.csv``, ``checkpoint.npz``,
``population.npz``, ``best_params.json`` (written once, for the final choice),
``score_history.png``, ``best/`` and ``summary.json``.
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mjxgait.cli.common import load_params, resolve_config, use_compile_cache


class SweepResult(NamedTuple):
    """``best_theta (n_free,)``: the final choice (the search's best, refined when that
    improved it); ``best_params``: its named values (all parameters); ``best_score``: its
    fitness re-evaluated alone (higher is better); ``history (generations,
    len(HISTORY_COLUMNS))``: history.csv's rows; ``summary``: summary.json's content (its
    ``best_gait`` from the best's summary); ``search``: the
    :class:`~mjxgait.search.driver.CMAResult`; ``evaluation``: the
    :func:`~mjxgait.output.report.evaluate_one` dict of the best; ``best_summary``: the best
    gait's summary.json (``best/``); ``out``: the run folder or None. In a run of several
    processes (:mod:`mjxgait.search.distributed`) only process 0 refines, evaluates and
    writes; the others return after the search, with the search's best, a ``summary`` that
    says so, empty ``evaluation`` and ``best_summary``, and ``out`` None."""

    best_theta: np.ndarray
    best_params: dict
    best_score: float
    history: np.ndarray
    summary: dict
    search: Any
    evaluation: dict
    best_summary: dict
    out: Path | None


def run_sweep(config=None, out=None, *, sets=(), resume: bool = False, progress: bool = True,
              video: bool = True, say=None, cache: bool = True, **over) -> SweepResult:
    """Run a sweep of ``config`` (a :class:`~mjxgait.scenario.config.Config`, a config name or
    TOML path, or None: the embedded default) with ``sets`` (``"key=value"`` strings, as
    ``--set``) and keyword overrides ``over`` (dotted keys or ``__`` for the dot:
    ``run_sweep("default", duration_s=1.0, optimizer__population=8)``). ``out``: the run
    folder (None: no files; the best gait's summary is made in a temporary folder);
    ``resume``: continue the run in ``out`` (its config.toml is the config then; ``config``
    None, or that file's Config as the caller loaded it). ``progress``: the progress bar and ``[mjxgait]`` lines (``say``: a
    :class:`~mjxgait.cli.progress.Progress` to report through); ``video``: the best gait's
    video when ``output.video`` is on. ``cache``: compile through the persistent compilation
    cache the commands use (:func:`mjxgait.cli.common.use_compile_cache`:
    ``~/.cache/mjxgait/jax``, or the folder you set in ``JAX_COMPILATION_CACHE_DIR`` / jax's
    ``jax_compilation_cache_dir``), so what one run compiled the next one reuses; False
    changes no process setting (a cache you set up yourself is still used).
    Raises ConfigError for a config or resume that cannot run."""
    if cache:
        use_compile_cache()
    from mjxgait.core.errors import ConfigError
    from mjxgait.cli.progress import Progress
    from mjxgait.scenario.config import Config, to_toml
    from mjxgait.scenario.experiment import build_experiment
    from mjxgait.scenario.runs import cma_config, search_start
    from mjxgait.search.checkpoint import CheckpointError, read_checkpoint_meta
    from mjxgait.search.distributed import check_same, is_leader

    t0 = time.perf_counter()
    say = say or Progress(quiet=not progress)
    out = None if out is None else Path(out)
    if resume:
        if out is None or not (out / "config.toml").is_file() or not (out / "checkpoint.npz").is_file():
            raise ConfigError(f"--resume {out}: no config.toml/checkpoint.npz there")
        if config is not None and not isinstance(config, Config):
            raise ConfigError("--resume takes its config from the run folder; drop CONFIG")
        cfg = resolve_config(out / "config.toml" if config is None else config, sets, over)
        try:
            saved = read_checkpoint_meta(out / "checkpoint.npz")
        except CheckpointError as e:
            raise ConfigError(str(e)) from None
    else:
        cfg = resolve_config(config, sets, over)
    if cfg.optimizer.islands > 1 or cfg.scenarios.extra:
        raise ConfigError(f"{cfg.name}: optimizer.islands = {cfg.optimizer.islands} and scenarios.extra "
                          f"({len(cfg.scenarios.extra)} scenarios) are portfolio settings that sweep does not "
                          f"use; run python -m mjxgait.portfolio {cfg.name}, or --set optimizer.islands=1 "
                          f"--set scenarios.extra=[]")
    cma = cma_config(cfg)
    if resume and saved.get("config") != cma.fingerprint():
        raise ConfigError(f"--resume {out}: the checkpoint was written with other optimizer settings "
                          f"({saved.get('config')}); only generations, target, chunk and devices may change")
    # several processes (mjxgait.search.distributed): the same run everywhere, process 0 writes
    check_same(to_toml(cfg) + f"\nresume = {bool(resume)}, generation {saved['generation'] if resume else 0}")
    ex = build_experiment(cfg)
    theta0 = search_start(ex, load=load_params)
    if out is not None and is_leader():
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.toml").write_text(to_toml(cfg))
    try:
        return _run(ex, cma, out, resume, progress and is_leader(), video, say, theta0, t0)
    except BaseException as e:
        if out is not None and (out / "checkpoint.npz").is_file():
            e.run_dir = out          # cli.run_main prints "continue with --resume <out>"
        elif out is not None and isinstance(e, KeyboardInterrupt):
            say(f"interrupted before the first checkpoint: nothing to resume in {out}")
        raise


def _run(ex, cma, out, resume, progress, video, say, theta0, t0) -> SweepResult:
    """Everything after the checks: search, refinement, the best gait's outputs."""
    from mjxgait.core.errors import ConfigError
    from mjxgait.cli.program_cache import rollout_compiler
    from mjxgait.cli.progress import progress_bar
    from mjxgait.cli.provenance import SWEEP_UNITS, code_version, provenance
    from mjxgait.core.versions import installed_versions
    from mjxgait.output import plots
    from mjxgait.output.report import clean_json, evaluate_one, write_outputs
    from mjxgait.scenario.runs import maybe_refine, search
    from mjxgait.search.checkpoint import HISTORY_COLUMNS, CheckpointError
    from mjxgait.search.distributed import is_leader

    cfg = ex.cfg
    n_dev = len(cma.resolve_devices())
    say(f"{cfg.name}: {cfg.controller.arch} controller, {ex.spec.n_free} free parameters, population "
        f"{cma.population} x {cma.generations} generations{f' on {n_dev} devices' if n_dev > 1 else ''}, "
        f"{cfg.duration_s:g} s per rollout -> {out if out is not None else '(no run folder)'}")
    try:
        res = search(ex, cma, out_dir=out, resume=resume, progress=progress_bar(progress, say), theta0=theta0)
    except CheckpointError as e:
        raise ConfigError(str(e)) from None
    if not is_leader():      # several processes: the search was the shared work; process 0 does the rest
        theta = np.asarray(res.best_theta)
        return SweepResult(theta, ex.spec.to_dict(theta), res.best_fitness, res.history,
                           {"process": "not 0: the run's files and summary are process 0's"}, res, {}, {}, None)
    theta, refine_info = maybe_refine(ex, np.asarray(res.best_theta), progress=progress, say=say)
    say("evaluating the best parameters in full (-> best/)")
    ev = evaluate_one(ex, theta, say=say, compile_step=rollout_compiler(ex, say))
    best_params_path = None
    if out is not None:
        best_params_path = ex.spec.save(out / "best_params.json", theta, fitness=ev["fitness"],
                                        config=cfg.name, generations=res.generations,
                                        versions=installed_versions())
        if cfg.output.figures and len(res.history):
            plots.score_history(res.history, list(HISTORY_COLUMNS), out / "score_history.png")
        best = write_outputs(ex, ev, out / "best", figures=cfg.output.figures, video=cfg.output.video and video,
                             say=say, extra=provenance(cfg.seed))
    else:
        with tempfile.TemporaryDirectory(prefix="mjxgait-sweep-best-") as tmp:
            best = write_outputs(ex, ev, Path(tmp), figures=False, video=False, say=say,
                                 extra=provenance(cfg.seed))
    sim_seconds = float(np.nansum(res.history[:, list(HISTORY_COLUMNS).index("sim_s")])) \
        if len(res.history) else 0.0
    summary = clean_json({
        "config": cfg.name, "best_score": ev["fitness"], "generations": res.generations,
        "population": res.population, "restarts": res.restarts, "evaluations": res.evaluations,
        "wall_s": time.perf_counter() - t0, "optimizer_wall_s": res.wall_s,
        "sim_seconds": sim_seconds,
        "best_params": None if best_params_path is None else str(best_params_path.resolve()),
        "n_free": ex.spec.n_free, "stop_reason": res.stop_reason, "refine": refine_info,
        "best_terms": ev["terms"], "best_gait": {k: best[k] for k in (
            "distance_m", "speed_m_s", "fell", "fall_time_s", "period_s", "xcorr", "xcorr_signals")},
        "history": "history.csv" if out is not None else None, "best_dir": "best" if out is not None else None,
        "seed": cfg.seed, "code_version": code_version(), "versions": installed_versions(),
        "units": SWEEP_UNITS,
        "search_best_score": res.best_fitness, "fitness_direction": "higher is better",
        "best_score_note": rescored_note(cfg, res, refine_info, ev["fitness"]), "verdict": best["verdict"],
    })
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    return SweepResult(np.asarray(theta), ex.spec.to_dict(theta), ev["fitness"], res.history, summary, res,
                       ev, best, out)


def rescored_note(cfg, res, refine_info, final: float) -> str:
    """Why the sweep's final best score differs from its progress bar's: what the final
    re-evaluation is, how the search had scored its best, and which way is better."""
    from mjxgait.cli.progress import r4
    from mjxgait.search.fidelity import active_stages
    o, fid = cfg.objective, cfg.optimizer.fidelity
    how = [f"in a batch of {res.population} candidates, which need not round exactly as a lone rollout"]
    if o.robust_starts > 1:
        how.append(f"as the {o.robust_reduce} over {o.robust_starts} starts with forward speed offsets "
                   f"within +-{o.robust_speed:g} m/s")
    stages, _ = active_stages(fid.stages_s, fid.keep, cfg.duration_s)
    if stages:
        how.append(f"through the multi-fidelity stages ending at {', '.join(f'{t:g}' for t in stages)} s")
    refined = refine_info is not None and bool(refine_info.get("improved"))
    same = final is not None and r4(final) == r4(res.best_fitness)
    return (f"best score {r4(final)} = the best parameters{', after gradient refinement,' if refined else ''} "
            f"re-evaluated alone (one {cfg.duration_s:g}-s rollout from the nominal start); the progress "
            f"bar's {r4(res.best_fitness)}{' (the same)' if same else ''} is the search's score of its best"
            f"{' before refinement' if refined else ''} ({'; '.join(how)}). Fitness: higher is better")
