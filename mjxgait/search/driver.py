"""The CMA-ES host loop: one call of the jitted generation (:func:`mjxgait.search.cmaes.make_generation`)
per generation, the restart rule, the stop rules, and reports to callbacks
(:mod:`mjxgait.search.callbacks`); the loop itself writes no file.

Stops: ``cfg.generations`` done (``stop_reason="generations"``), best so far ``>= cfg.target``
(``"target"``), ``cfg.max_wall_s`` seconds of wall time in this call (``"wall_time"``), or a
callback's ``on_generation`` returning True (``"callback"``); each ends normally (``on_end``:
final checkpoint and outputs). An exception (e.g. KeyboardInterrupt) ends it without
``on_end``: the last checkpoint (at the latest the one of generation 0, written before the
first compile) resumes bit-identically to an uninterrupted run.

Several processes (:mod:`mjxgait.search.distributed`): every process runs this loop on the
same replicated state; the stop decision is process 0's, and only process 0 writes the run
folder (the others read its checkpoint on a resume).
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable, NamedTuple, Sequence

import jax
import numpy as np
from jax.sharding import Mesh

from mjxgait.core.params import ParamSpec
from mjxgait.search.callbacks import Callback, CompileEvent, GenerationInfo, RunStart, standard_callbacks
from mjxgait.search.checkpoint import HISTORY_COLUMNS, CheckpointError, load_checkpoint, read_checkpoint_meta
from mjxgait.search.cmaes import CMAConfig, OptState, init_state, make_generation, maybe_restart
from mjxgait.search.distributed import agree, is_leader

#: The stop reasons (``CMAResult.stop_reason``).
STOPS = ("generations", "target", "wall_time", "callback")


class CMAResult(NamedTuple):
    """``best_theta (n_free,)`` bounded; ``best_params`` named (all params); ``history``
    ``(generations, len(HISTORY_COLUMNS))`` rows as in history.csv; ``state`` final OptState;
    ``last_population``: the last evaluated generation, dict with ``generation``, ``restart``,
    ``theta (pop, n_free)``, ``fitness (pop,)``, ``failed (pop,)``, ``terms`` (dict of
    ``(pop,)``), None if no generation was ever evaluated
    (:func:`~mjxgait.search.checkpoint.population_arrays`). ``wall_s``: cumulative optimiser
    wall time [s]; ``evaluations``: candidates evaluated in total."""

    best_theta: np.ndarray
    best_fitness: float
    best_params: dict
    history: np.ndarray
    generations: int
    restarts: int
    population: int
    evaluations: int
    wall_s: float
    stop_reason: str
    state: OptState
    last_population: dict | None = None


def fresh_start(spec: ParamSpec, cfg: CMAConfig, theta0=None) -> RunStart:
    """Generation 0 of a new run: mean ``theta0 (n_free,)`` (default the spec's free
    defaults), PRNG key ``PRNGKey(cfg.seed)``, zeroed counters."""
    base_mean = spec.defaults(free_only=True) if theta0 is None else np.asarray(theta0, np.float32)
    meta = dict(generation=0, restart=0, population=cfg.population, local_best=-math.inf, stall=0,
                wall_s=0.0, evaluations=0, config=cfg.fingerprint(), n_free=spec.n_free,
                free_names=list(spec.free_names), base_mean=[float(x) for x in base_mean])
    return RunStart(init_state(spec, cfg, theta0=base_mean), jax.random.PRNGKey(cfg.seed), meta,
                    [], None, False, cfg, spec)


def checkpoint_start(path, spec: ParamSpec, cfg: CMAConfig) -> RunStart:
    """The run saved in checkpoint ``path``; :class:`CheckpointError` if it is unreadable or
    was written with another config fingerprint or free parameters."""
    saved = read_checkpoint_meta(path)
    if saved.get("config") != cfg.fingerprint() or saved.get("free_names") != list(spec.free_names):
        raise CheckpointError(f"checkpoint {path} was written with another config/spec: {saved.get('config')}")
    state, key, meta, history, last = load_checkpoint(path, init_state(spec, cfg, population=saved["population"]))
    return RunStart(state, key, meta, list(history), last, True, cfg, spec)


def run_cmaes(fitness_fn: Callable, spec: ParamSpec, cfg: CMAConfig, *, out_dir=None,
              checkpoint_every: int = 10, resume: bool | str = False, callbacks: Sequence[Callback] = (),
              progress: bool | Callback = True, theta0=None, per_candidate: bool = False,
              mesh: Mesh | None = None, best_params: bool = True) -> CMAResult:
    """Run CMA-ES for ``cfg.generations`` generations (one jitted call each).

    ``fitness_fn``: see :func:`~mjxgait.search.cmaes.make_generation`. With ``out_dir``, the
    :func:`~mjxgait.search.callbacks.standard_callbacks` write ``history.csv``,
    ``checkpoint.npz`` (every ``checkpoint_every`` generations and at the end),
    ``best_params.json`` (unless ``best_params=False``: a caller that writes its own final
    choice, as the sweep) and ``population.npz``; ``progress`` shows a tqdm bar (or is the
    progress callback: :func:`~mjxgait.search.callbacks.standard_callbacks`). ``callbacks``
    are called after those. ``resume=True`` continues from ``out_dir/checkpoint.npz``
    bit-identically to an uninterrupted run (``"auto"``: only if it exists). ``mesh``: see
    :func:`~mjxgait.search.cmaes.make_generation` (default ``cfg.mesh()`` from
    ``cfg.devices``); the result is the same for any device count. In a run of several
    processes only process 0 writes ``out_dir``; the others only read its checkpoint.
    """
    out = Path(out_dir) if out_dir is not None else None
    ckpt = out / "checkpoint.npz" if out is not None else None
    mesh = cfg.mesh() if mesh is None else mesh
    if resume and (out is None or (resume is True and not ckpt.is_file())):
        raise FileNotFoundError(f"resume requested but no checkpoint at {ckpt}")
    start = checkpoint_start(ckpt, spec, cfg) if resume and ckpt.is_file() else fresh_start(spec, cfg, theta0)
    cbs = standard_callbacks(out if is_leader() else None, spec, checkpoint_every=checkpoint_every,
                             progress=progress, best_params=best_params) + list(callbacks)
    return drive(fitness_fn, start, cbs, per_candidate=per_candidate, mesh=mesh)


def _history_row(meta: dict, s, pop: int) -> list:
    """This generation's row of HISTORY_COLUMNS (``meta`` after its counters advanced)."""
    return [meta["generation"], float(s.best), float(s.mean), int(s.n_failed), float(s.sigma),
            meta["wall_s"], float(s.best_fitness), meta["restart"], pop,
            float(np.sum(s.terms["sim_s"])) if "sim_s" in s.terms else float("nan")]


def drive(fitness_fn: Callable, start: RunStart, callbacks: Sequence[Callback], *,
          per_candidate: bool = False, mesh: Mesh | None = None) -> CMAResult:
    """The loop of :func:`run_cmaes` from ``start`` (:func:`fresh_start` or
    :func:`checkpoint_start`), reporting to ``callbacks`` (module docstring)."""
    spec, cfg = start.spec, start.cfg
    gens = {}

    def gen_fn(pop):
        if pop not in gens:
            gens[pop] = make_generation(fitness_fn, spec, cfg, population=pop, per_candidate=per_candidate,
                                        mesh=mesh)
        return gens[pop]

    state, key, meta, last = start.state, start.key, dict(start.meta), start.last
    rows = list(start.history)
    base_mean = np.asarray(meta["base_mean"], np.float32)      # restarts "from init" use the original mean
    t_start, wall0 = time.perf_counter(), meta["wall_s"]
    stop_reason = "generations"
    compiled = set()
    try:
        for cb in callbacks:
            cb.on_start(start)
        while meta["generation"] < cfg.generations:
            pop = meta["population"]
            key, sub = jax.random.split(key)
            first = pop not in compiled
            if first:
                name = f"the generation program ({cfg.strategy}, population {pop}, {spec.n_free} free parameters)"
                for cb in callbacks:
                    cb.on_compile(CompileEvent(name, pop, None))
                t_c = time.perf_counter()
            state, stats = gen_fn(pop)(state, sub)
            s = jax.device_get(stats)
            if first:
                compiled.add(pop)
                event = CompileEvent(name, pop, time.perf_counter() - t_c)
                for cb in callbacks:
                    cb.on_compile(event)
            meta = dict(meta, generation=meta["generation"] + 1, evaluations=meta["evaluations"] + pop,
                        wall_s=wall0 + time.perf_counter() - t_start)
            row = _history_row(meta, s, pop)
            last = dict(generation=meta["generation"], restart=meta["restart"], theta=s.theta,
                        fitness=s.fitness, failed=s.failed, terms=dict(s.terms))
            rows.append(row)
            state, meta = maybe_restart(state, s, meta, spec, cfg, base_mean)
            info = GenerationInfo(meta["generation"], s, state, key, meta, row, rows, last,
                                  meta["generation"] >= cfg.generations)
            stop = [bool(cb.on_generation(info)) for cb in callbacks]
            if cfg.target is not None and float(s.best_fitness) >= cfg.target:
                stop_reason = "target"
            if cfg.max_wall_s and time.perf_counter() - t_start >= cfg.max_wall_s:
                stop_reason = "wall_time"
            if any(stop):
                stop_reason = "callback"
            stop_reason = STOPS[agree(STOPS.index(stop_reason))]      # several processes: process 0's
            if stop_reason != "generations":
                break
        best_theta = np.asarray(state.best_theta)
        best_fit = float(state.best_fitness)
        best_params = spec.to_dict(best_theta) if np.all(np.isfinite(best_theta)) else {}
        result = CMAResult(best_theta, best_fit, best_params, np.array(rows).reshape(-1, len(HISTORY_COLUMNS)),
                           meta["generation"], meta["restart"], meta["population"], meta["evaluations"],
                           meta["wall_s"], stop_reason, state, last)
        for cb in callbacks:
            cb.on_end(result)
        return result
    finally:
        for cb in callbacks:
            cb.close()
