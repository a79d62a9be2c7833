"""What the CMA-ES driver reports to, as brax's ``progress_fn``: a :class:`Callback` per concern.

:func:`mjxgait.search.driver.run_cmaes` calls, in list order, ``on_start`` once (before the
first compile), ``on_compile`` around the first generation of every population size,
``on_generation`` after every generation, ``on_end`` after a normal end (generations done,
target, wall time or a callback's stop) and ``close`` always (also after an exception such as
KeyboardInterrupt, where ``on_end`` is skipped: the last checkpoint stands and resumes).

Concrete callbacks write the run folder (:mod:`mjxgait.search.checkpoint` formats):
:class:`HistoryWriter` (history.csv), :class:`Checkpointer` (checkpoint.npz, population.npz),
:class:`BestParamsWriter` (best_params.json) and :class:`ProgressBar` (tqdm, and the compile
lines the shells hand it). :func:`standard_callbacks` is the set ``run_cmaes(out_dir=...)`` uses.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mjxgait.core.params import ParamSpec
from mjxgait.search.checkpoint import HISTORY_COLUMNS, format_history_row, save_checkpoint, save_population
from mjxgait.search.cmaes import CMAConfig, GenStats, OptState


class RunStart(NamedTuple):
    """Where a run starts: ``state``/``key`` (PRNG key) to continue from, ``meta`` (driver
    counters, the checkpoint's ``meta``), ``history`` (list of earlier rows of
    ``HISTORY_COLUMNS``), ``last`` (last evaluated generation or None), ``resumed`` (from a
    checkpoint), ``cfg``, ``spec``."""

    state: OptState
    key: Any
    meta: dict
    history: list
    last: dict | None
    resumed: bool
    cfg: CMAConfig
    spec: ParamSpec


class CompileEvent(NamedTuple):
    """The first generation of a population size (it includes the compile): ``name`` of the
    program, ``population``; ``seconds`` None before it, its wall time [s] (compile + run) after."""

    name: str
    population: int
    seconds: float | None


class GenerationInfo(NamedTuple):
    """After one generation: ``generation`` (generations done), ``stats`` (:class:`GenStats`,
    on the host), ``state``/``key`` and ``meta`` after the restart rule (what a resume continues
    from), ``row`` (this generation's history row), ``history`` (all rows so far, read-only),
    ``last`` (this generation's population, :func:`~mjxgait.search.checkpoint.population_arrays`
    input), ``done`` (``cfg.generations`` reached)."""

    generation: int
    stats: GenStats
    state: OptState
    key: Any
    meta: dict
    row: list
    history: list
    last: dict
    done: bool


class Callback:
    """Base class with no-op hooks; ``on_generation`` returning True stops the run
    (``stop_reason="callback"``)."""

    def on_start(self, start: RunStart) -> None:
        pass

    def on_compile(self, event: CompileEvent) -> None:
        pass

    def on_generation(self, info: GenerationInfo) -> bool | None:
        return None

    def on_end(self, result) -> None:
        """``result``: the :class:`~mjxgait.search.driver.CMAResult`."""

    def close(self) -> None:
        pass


class HistoryWriter(Callback):
    """``out_dir/history.csv``: rewritten with the earlier rows at the start (a resume keeps
    them), one row appended per generation."""

    def __init__(self, out_dir):
        self.path = Path(out_dir) / "history.csv"

    def on_start(self, start):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(HISTORY_COLUMNS)
            w.writerows([format_history_row(r) for r in start.history])

    def on_generation(self, info):
        with open(self.path, "a", newline="") as fh:
            csv.writer(fh).writerow(format_history_row(info.row))


class Checkpointer(Callback):
    """``out_dir/checkpoint.npz`` at generation 0 of a fresh run (before the first compile, so
    a run stopped at any moment from there on can be resumed and then equals an uninterrupted
    one), every ``every`` generations, at the last one and at the end; ``every=0`` writes no
    checkpoint. ``out_dir/population.npz`` (the last evaluated generation, with ``names``) at
    the end."""

    def __init__(self, out_dir, names, every: int = 10):
        self.out, self.names, self.every = Path(out_dir), list(names), int(every)
        self.path = self.out / "checkpoint.npz"
        self._latest = None

    def on_start(self, start):
        self.out.mkdir(parents=True, exist_ok=True)
        self._latest = (start.state, start.key, start.meta, start.history, start.last)
        if self.every and not start.resumed:
            save_checkpoint(self.path, start.state, start.key, start.meta, np.array(start.history), None)

    def on_generation(self, info):
        self._latest = (info.state, info.key, info.meta, info.history, info.last)
        if self.every and (info.generation % self.every == 0 or info.done):
            save_checkpoint(self.path, info.state, info.key, info.meta, np.array(info.history), info.last)

    def on_end(self, result):
        state, key, meta, history, last = self._latest
        if self.every:
            save_checkpoint(self.path, state, key, meta, np.array(history), last)
        if last is not None:
            save_population(self.out / "population.npz", last, self.names)


class BestParamsWriter(Callback):
    """``out_dir/best_params.json`` (:meth:`ParamSpec.save`, with fitness and generations) at
    the end, if a finite best exists."""

    def __init__(self, out_dir, spec: ParamSpec):
        self.path, self.spec = Path(out_dir) / "best_params.json", spec

    def on_end(self, result):
        if result.best_params:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            from mjxgait.core.versions import installed_versions
            self.spec.save(self.path, result.best_theta, fitness=result.best_fitness,
                           generations=result.generations, versions=installed_versions())


class ProgressBar(Callback):
    """tqdm bar over ``cfg.generations`` (best so far, generation best and mean, sigma,
    failures, population); ``enabled=False`` shows nothing. The shells add the compile lines:
    ``say(msg)`` prints them (None: none), ``expect(name) -> str`` says what to expect of
    compiling program ``name`` and ``remember(name, seconds)`` records its first generation's
    wall time [s] (compile + run) for the next estimate (None: neither;
    :func:`mjxgait.cli.progress.progress_bar` passes all three). ``remember`` is called even
    when not ``enabled``."""

    def __init__(self, enabled: bool = True, *, say=None, expect=None, remember=None):
        self.enabled = enabled
        self.say = say if (say is not None and enabled) else (lambda msg: None)
        self.expect, self.remember = expect, remember
        self.bar = None

    def on_start(self, start):
        from tqdm.auto import tqdm
        self.bar = tqdm(total=start.cfg.generations, initial=min(start.meta["generation"], start.cfg.generations),
                        desc=f"{start.cfg.strategy}", disable=not self.enabled, dynamic_ncols=True)

    def on_compile(self, event):
        self.bar.clear()
        if event.seconds is None:
            hint = f" ({self.expect(event.name)})" if self.expect is not None else ""
            self.say(f"compiling {event.name}{hint}; the first generation includes it ...")
            return
        if self.remember is not None:
            self.remember(event.name, event.seconds)
        self.say(f"first generation (compile + run) took {event.seconds:.3g} s")

    def on_generation(self, info):
        s = info.stats
        self.bar.update(1)
        self.bar.set_postfix(best=f"{float(s.best_fitness):.4g}", gen_best=f"{float(s.best):.4g}",
                             mean=f"{float(s.mean):.4g}", sigma=f"{float(s.sigma):.3g}",
                             failed=int(s.n_failed), pop=int(info.row[8]))

    def close(self):
        if self.bar is not None:
            self.bar.close()


def standard_callbacks(out_dir, spec: ParamSpec, *, checkpoint_every: int = 10,
                       progress: bool | Callback = True, best_params: bool = True) -> list[Callback]:
    """The callbacks of ``run_cmaes(out_dir=..., checkpoint_every=..., progress=...)``:
    history.csv, progress, checkpoint.npz + population.npz, best_params.json (unless
    ``best_params=False``; ``out_dir`` None: the progress only). ``progress``: a
    :class:`ProgressBar` shown or not, or the progress callback itself (the shells' bar with
    compile lines)."""
    bar = progress if isinstance(progress, Callback) else ProgressBar(bool(progress))
    if out_dir is None:
        return [bar]
    return [HistoryWriter(out_dir), bar, Checkpointer(out_dir, spec.free_names, checkpoint_every),
            *([BestParamsWriter(out_dir, spec)] if best_params else [])]
