"""``mjxgait.run_portfolio``: the portfolio of ``python -m mjxgait.portfolio`` as one call.

K CMA-ES islands and S scenarios per candidate in one batch per generation
(:mod:`mjxgait.scenario.portfolio_problem`, :mod:`mjxgait.search.portfolio`), stopped by
``optimizer.generations`` or by this call's ``budget_s``, resumable from its checkpoint
on any device. With an ``out`` folder it writes at most seven files (a device call returns
eight): ``config.toml``, ``portfolio.npz`` (the checkpoint), ``history.csv`` (one row per
island per generation), ``islands.csv`` (one row per island), ``best_params.json`` (every
island's verified best, named), ``summary.json`` (one record per call: device, wall time,
generations, simulated seconds per second, where the time went) and nothing else; the
caller's log is the eighth.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mjxgait.cli.common import load_params, resolve_config, use_compile_cache

FILES = ("config.toml", "portfolio.npz", "history.csv", "islands.csv", "best_params.json", "summary.json")
ISLAND_COLUMNS = ("island", "label", "seed", "target_speed", "best_score", "best_batch_score", "best_generation",
                  "restarts", "proposed", "reproduced")


class PortfolioRun(NamedTuple):
    """``result``: the :class:`~mjxgait.search.portfolio.PortfolioResult`; ``summary``:
    summary.json's content; ``best_params``: one dict per island (``label``, ``score``,
    ``params`` {name: value} of all parameters, None before a verified best); ``out``."""

    result: Any
    summary: dict
    best_params: list
    out: Path | None


def run_portfolio(config=None, out=None, *, sets=(), resume: bool = False, budget_s: float | None = None,
                  progress: bool = True, say=None, cache: bool = True, **over) -> PortfolioRun:
    """Run (or, with ``resume``, continue) the portfolio of ``config`` (a Config, a name or
    a TOML path; with ``resume`` the run folder's config.toml) with ``sets`` / ``over`` as
    :func:`mjxgait.run_sweep`. ``budget_s``: stop before the generation that would pass this
    many seconds of this call. ``cache``: compile through the persistent compilation cache
    the commands use (:func:`mjxgait.cli.common.use_compile_cache`:
    ``~/.cache/mjxgait/jax``, or the folder you set in ``JAX_COMPILATION_CACHE_DIR`` / jax's
    ``jax_compilation_cache_dir``), so what one run compiled the next one reuses; False
    changes no process setting (a cache you set up yourself is still used).
    Raises ConfigError for a config or resume that cannot run. In a run of several processes
    (:mod:`mjxgait.search.distributed`) the islands split over the devices of all of them,
    every process returns the same result and only process 0 writes ``out``."""
    if cache:
        use_compile_cache()
    from mjxgait.cli.progress import Progress
    from mjxgait.core.errors import ConfigError
    from mjxgait.scenario.config import to_toml
    from mjxgait.scenario.experiment import build_experiment
    from mjxgait.scenario.portfolio_problem import build_portfolio
    from mjxgait.scenario.runs import cma_config
    from mjxgait.search.checkpoint import CheckpointError
    from mjxgait.search.distributed import check_same, is_leader
    from mjxgait.search.portfolio import run_portfolio as drive

    t0 = time.perf_counter()
    say = say or Progress(quiet=not progress)
    out = None if out is None else Path(out)
    if resume:
        if out is None or not (out / "config.toml").is_file() or not (out / "portfolio.npz").is_file():
            raise ConfigError(f"--resume {out}: no config.toml/portfolio.npz there")
        cfg = resolve_config(out / "config.toml" if config is None else config, sets, over)
    else:
        cfg = resolve_config(config, sets, over)
    cma = cma_config(cfg, restart_mode="same")
    # several processes (mjxgait.search.distributed): the same run everywhere, process 0 writes
    check_same(to_toml(cfg) + f"\nresume = {bool(resume)}")
    ex = build_experiment(cfg)
    pp = build_portfolio(ex, load=load_params)
    K, S = len(pp.starts), len(pp.scenario_names)
    say(f"{cfg.name}: {K} islands x population {cma.population} x {S} scenarios = "
        f"{K * cma.population * S} rollouts of {cfg.duration_s:g} s per generation, {ex.spec.n_free} free "
        f"parameters -> {out if out is not None else '(no run folder)'}")
    if out is not None and is_leader():
        out.mkdir(parents=True, exist_ok=True)
        if not resume:
            (out / "config.toml").write_text(to_toml(cfg))

    def report(info):
        best = max((m["best_score"] for m in info["islands"]), default=float("nan"))
        say(f"generation {info['generation']}: {info['seconds']:.1f} s, best verified {best:.4f}")

    # what a resume must match besides the CMA settings: the config, less what may change
    # between calls (the run's length, wall time and devices)
    extra = dict(config=json.loads(json.dumps(cfg.to_dict(), default=str)), scenarios=pp.scenario_rows.tolist())
    for key in ("generations", "max_wall_s", "devices"):
        extra["config"]["optimizer"].pop(key, None)
    try:
        res = drive(pp.fitness_fn, ex.spec, cma, pp.starts, verify_fn=pp.verify_fn,
                    verify_every=cfg.optimizer.verify_every, verify_tol=cfg.optimizer.verify_tol,
                    checkpoint=None if out is None else out / "portfolio.npz", resume=resume, budget_s=budget_s,
                    fingerprint_extra=extra, on_generation=report if progress else None)
    except CheckpointError as e:
        raise ConfigError(str(e)) from None
    best = [dict(label=m["label"], score=m["best_score"] if m["best_theta"] is not None else None,
                 params=None if m["best_theta"] is None else ex.spec.to_dict(np.asarray(m["best_theta"], np.float32)))
            for m in res.islands]
    summary = make_summary(cfg, cma, pp, res, time.perf_counter() - t0)
    if out is not None and is_leader():
        write_files(out, res, pp, best, summary)
    return PortfolioRun(res, summary, best, out)


def make_summary(cfg, cma, pp, res, wall_s: float) -> dict:
    """summary.json: the run's size, every call's record, each island's result and the
    share of proposed bests that reproduced outside their batch."""
    from mjxgait.cli.provenance import code_version
    from mjxgait.core.versions import installed_versions
    from mjxgait.output.report import clean_json
    proposed = sum(m["proposed"] for m in res.islands)
    reproduced = sum(m["reproduced"] for m in res.islands)
    scored = [m for m in res.islands if m["best_theta"] is not None]
    top = max(scored, key=lambda m: m["best_score"]) if scored else None
    return clean_json({
        "config": cfg.name, "islands": len(pp.starts), "population": cma.population,
        "scenarios": list(pp.scenario_names), "scenario_reduce": cfg.scenarios.reduce,
        "candidates_per_generation": len(pp.starts) * cma.population,
        "rollouts_per_generation": len(pp.starts) * cma.population * len(pp.scenario_names),
        "duration_s": cfg.duration_s, "generations": res.generations, "stop_reason": res.stop_reason,
        "calls": res.calls, "wall_s_this_call": wall_s,
        "proposed_bests": proposed, "reproduced_bests": reproduced,
        "reproduced_share": reproduced / proposed if proposed else None,
        "best_island": None if top is None else top["label"], "best_score": None if top is None else top["best_score"],
        "islands_result": [{k: v for k, v in m.items() if k != "best_theta"} for m in res.islands],
        "fitness_direction": "higher is better", "seed": cfg.seed, "code_version": code_version(),
        "versions": installed_versions()})


def write_files(out: Path, res, pp, best: list, summary: dict) -> None:
    """history.csv, islands.csv, best_params.json and summary.json (the checkpoint is the driver's)."""
    from mjxgait.search.portfolio import PORTFOLIO_COLUMNS
    with open(out / "history.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(PORTFOLIO_COLUMNS)
        for r in res.history:
            w.writerow([int(r[0]), int(r[1]), *(repr(float(x)) for x in r[2:4]), int(r[4]), repr(float(r[5])),
                        f"{r[6]:.3f}", *(repr(float(x)) for x in r[7:9]), int(r[9]), f"{r[10]:.6g}"])
    with open(out / "islands.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(ISLAND_COLUMNS)
        for k, m in enumerate(res.islands):
            w.writerow([k, m["label"], m["seed"], round(float(pp.objectives[k, -3]), 6), m["best_score"], m["best_batch_score"],
                        m["best_generation"], m["restart"], m["proposed"], m["reproduced"]])
    (out / "best_params.json").write_text(json.dumps({"islands": best}, indent=1, allow_nan=False, default=float))
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))


def export_island(out: Path, island: int, path: Path) -> Path:
    """Write island ``island``'s verified best of the run folder ``out`` as a parameter file
    (``--params`` / ``sweeps/params/`` format) at ``path``."""
    from mjxgait.core.errors import ConfigError
    from mjxgait.scenario.experiment import build_experiment
    doc = json.loads((out / "best_params.json").read_text())["islands"]
    if not 0 <= island < len(doc) or doc[island]["params"] is None:
        raise ConfigError(f"{out}: island {island} has no verified best (islands: {len(doc)})")
    cfg = resolve_config(out / "config.toml", (), {})
    ex = build_experiment(cfg)
    theta = ex.spec.from_dict(doc[island]["params"], allow_missing=False)
    return ex.spec.save(path, theta, fitness=doc[island]["score"], config=cfg.name,
                        island=doc[island]["label"], source=str(out))
