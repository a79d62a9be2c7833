"""Time to a human-like gait (issue 26 part 2): how long CMA-ES needs, from the published
Geyer & Herr 2010 gains, to a gait that passes the core acceptance bands.

``python scripts/research/gpu/time_to_gait.py [CONFIG] --methods mf,cma --seeds 0,1,2 --population N
[--check-every G] [--bands 15] [--run-wall-s S | --total-wall-s S] [--set k=v ...] --json
OUT.json [--md OUT.md]`` (the script sets up the process as the command-line mains do, then
calls :func:`main` here). The pure part (band counts, summary, table) is
:mod:`mjxgait.benchmarks.time_to_gait_summary`.

Each run (method x seed) is the sweep's search (:func:`mjxgait.search.driver.run_cmaes` on
the config's ``search_fitness``, as ``python -m mjxgait.sweep``) started from the controller
defaults (``optimizer.init = "defaults"``: for ``human_walk`` the published gains, not a
shipped gait). ``mf`` keeps the config's multi-fidelity stages (``optimizer.fidelity``),
``cma`` is plain CMA-ES on the full rollout (stages off). Every ``--check-every``
generations (and at the last one) a callback re-simulates the *generation's* best candidate
(highest search fitness of that generation) for the config's full duration as ``python -m
mjxgait.simulate`` does (:func:`mjxgait.output.report.evaluate_one`), by default on the CPU
backend (``--check-device cpu``: the CPU re-simulation even on a GPU host), and counts the
core bands it passes: :data:`~mjxgait.analysis.gait.summary.CORE_BANDS` (19) + ``no_fall``
= 20. A run reaches the gait at the first checked generation whose best passes
``--bands`` of them; it stops there (unless ``--no-stop``) or when its budget is spent.

Times: ``wall_s`` is the optimiser's wall clock from the run's start (its first generation,
compile included) to the end of a generation, *minus* the time spent in the checks (they
run between generations, synchronously). ``first_generation_s`` is the first generation
with its compile; the later generations' median is ``generation_s_median``. Seeds after
the first of a method load the generation program from the persistent compilation cache.
``time_to_k`` gives, for every band count k, the first checked generation and wall time at
which the generation's best passed >= k bands (so runs that miss ``--bands`` can still be
compared at the highest k that every run reached: ``summary.common_k``). Resolution: the
check interval; the reported generation is the first *checked* one.

The JSON (rewritten after every check, so a run cut off by a timeout keeps its checks) holds
``info`` (device, versions, settings), ``start_check`` (the initial mean), ``runs`` and
``summary`` (per method: runs reaching the gait, median wall time and generations to it,
``mf_speedup`` = median plain / median multi-fidelity wall time to the gait when both
reached it in every run, and the same at ``common_k``).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import sys
import time
from pathlib import Path

import numpy as np

from mjxgait.benchmarks.time_to_gait_summary import (N_CORE, clean_json, core_band_names, count_core_bands, finite,
                                                     markdown, summarise, time_to_k)

METHODS = ("mf", "cma")


# -- the measurement --------------------------------------------------------------------------
class Checker:
    """The CPU-style re-simulation of one candidate: :func:`~mjxgait.output.report.evaluate_one`
    on an experiment of ``cfg`` built (and run) on ``device`` ("cpu" or "default")."""

    def __init__(self, cfg, device: str = "cpu"):
        import jax

        from mjxgait.scenario.experiment import build_experiment
        self.device_name = device
        self.dev = jax.devices("cpu")[0] if device == "cpu" else jax.devices()[0]
        with jax.default_device(self.dev):
            self.ex = build_experiment(cfg)

    def __call__(self, theta) -> dict:
        import jax

        from mjxgait.output.report import evaluate_one
        t0 = time.perf_counter()
        with jax.default_device(self.dev):
            ev = evaluate_one(self.ex, np.asarray(theta, np.float32))
        g = ev["gait_summary"]
        c = count_core_bands(g["acceptance"])
        m = ev["res"].metrics
        dur = float(m.duration_s)
        return {"bands": c["n"], "passed": c["passed"], "failed": c["failed"],
                "fell": bool(m.fell), "fall_time_s": round(float(m.fall_time_s), 3),
                "distance_m": round(float(m.distance_m), 4), "speed_m_s": round(float(m.distance_m) / dur, 4),
                "fitness": finite(ev["fitness"]), "check_s": time.perf_counter() - t0}


class _Deferred:
    """A :class:`Checker` still being built in a thread: the first call waits for it (the
    wait counts as check time, so it is not charged to the search)."""

    def __init__(self, future):
        self.future = future

    def __call__(self, theta) -> dict:
        t0 = time.perf_counter()
        c = self.future.result()
        r = c(theta)
        r["check_s"] = time.perf_counter() - t0
        return r


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _gen_best(last: dict):
    """(index, fitness) of the generation's best finite, non-failed candidate, or (None, None)."""
    fit = np.asarray(last["fitness"], np.float64)
    bad = np.asarray(last["failed"], bool) | ~np.isfinite(fit)
    if bad.all():
        return None, None
    i = int(np.argmax(np.where(bad, -np.inf, fit)))
    return i, float(fit[i])


def _make_callback(checker, run: dict, every: int, need: int, budget_s, stop_on_pass: bool, write, log):
    from mjxgait.search.callbacks import Callback
    from mjxgait.search.checkpoint import HISTORY_COLUMNS
    iw, isim = HISTORY_COLUMNS.index("wall_s"), HISTORY_COLUMNS.index("sim_s")

    class GaitCheck(Callback):
        def __init__(self):
            self.check_s = 0.0
            self.walls = []

        def on_generation(self, info):
            g = info.generation
            wall = float(info.row[iw]) - self.check_s      # optimiser time, checks excluded
            self.walls.append(wall)
            run["generations"] = g
            run["wall_s"] = wall
            run["sim_s_total"] = run.get("sim_s_total", 0.0) + float(info.row[isim])
            run["best_fitness"] = finite(info.stats.best_fitness)
            gens = np.diff([0.0] + self.walls)
            run["first_generation_s"] = float(gens[0])
            run["generation_s_median"] = float(np.median(gens[1:])) if len(gens) > 1 else None
            over = budget_s is not None and wall >= budget_s
            stop = over
            if g % every == 0 or info.done or over:
                i, fbest = _gen_best(info.last)
                c = {"generation": g, "wall_s": wall, "gen_best_fitness": fbest}
                if i is None:
                    c.update(bands=None, note="every candidate failed")
                else:
                    r = checker(info.last["theta"][i])
                    self.check_s += r["check_s"]
                    c.update(r)
                run["checks"].append(c)
                run["check_s_total"] = self.check_s
                if c["bands"] is not None:
                    run["best_bands"] = max(run.get("best_bands") or 0, c["bands"])
                    if c["bands"] >= need and not run.get("reached"):
                        run.update(reached=True, generation_to_gait=g, wall_s_to_gait=wall)
                        stop = stop or stop_on_pass
                log(f"[time_to_gait] {run['method']} seed {run['seed']}: generation {g}, {wall:.1f} s, "
                    f"best fitness {fbest}, bands {c['bands']}/{N_CORE} ({c.get('check_s', 0.0):.1f} s check)")
                run["time_to_k"] = time_to_k(run["checks"])
                write()
            return stop

    return GaitCheck()


def run_one(config, overrides, method: str, seed: int, population: int, generations: int,
            checker, every: int, need: int, budget_s, stop_on_pass: bool, write, log, run: dict) -> dict:
    """One search (``run`` is filled in place, so a cut-off run keeps what it had)."""
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    from mjxgait.scenario.runs import cma_config
    from mjxgait.search.driver import run_cmaes
    from mjxgait.search.fidelity import active_stages
    ov = list(overrides) + ['optimizer.init="defaults"', f"seed={seed}", f"optimizer.population={population}"]
    if method == "cma":
        ov += ["optimizer.fidelity.stages_s=[]", "optimizer.fidelity.keep=[]"]
    cfg = load_config(config, ov)
    ex = build_experiment(cfg)
    o = cfg.optimizer
    stages, keep = active_stages(o.fidelity.stages_s, o.fidelity.keep, cfg.duration_s)
    if method == "mf" and not stages:
        log(f"[time_to_gait] warning: {config} has no multi-fidelity stage below {cfg.duration_s} s; mf = cma")
    cma = cma_config(cfg, generations=generations, max_wall_s=None)
    run.update(population=o.population, stages_s=list(stages), keep=list(keep), duration_s=cfg.duration_s,
               n_free=ex.spec.n_free, budget_s=budget_s, reached=False, generation_to_gait=None,
               wall_s_to_gait=None, best_bands=None, checks=[], generations=0)

    cb = _make_callback(checker, run, every, need, budget_s, stop_on_pass, write, log)
    res = run_cmaes(ex.search_fitness, ex.spec, cma, progress=False, callbacks=[cb])     # as python -m mjxgait.sweep
    run["stop_reason"] = "gait" if run["reached"] and stop_on_pass else res.stop_reason
    if run["stop_reason"] == "callback":
        run["stop_reason"] = "budget"
    g = max(run["generations"], 1)
    run["sim_s_per_generation"] = run.get("sim_s_total", 0.0) / g
    return run


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python scripts/research/gpu/time_to_gait.py",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("config", nargs="?", default="human_walk", help="config name or TOML path (default human_walk)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for search and check alike (repeatable)")
    ap.add_argument("--methods", default="mf,cma", help="comma-separated: mf (multi-fidelity), cma (plain)")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated CMA-ES seeds")
    ap.add_argument("--population", type=int, default=None, help="population (default: the config's)")
    ap.add_argument("--generations", type=int, default=100000, help="generation cap per run")
    ap.add_argument("--check-every", type=int, default=1, help="check the generation's best every G generations")
    ap.add_argument("--bands", type=int, default=15, help=f"core bands (of {N_CORE}) a gait must pass")
    ap.add_argument("--check-device", choices=("cpu", "default"), default="cpu",
                    help="where the re-simulation runs (cpu: the CPU backend, also on a GPU host)")
    ap.add_argument("--run-wall-s", type=float, default=None, help="optimiser time budget of each run [s]")
    ap.add_argument("--total-wall-s", type=float, default=None,
                    help="budget of all runs together [s], from the program's start: each run gets the "
                         "time left divided by the runs left (overrides --run-wall-s where smaller)")
    ap.add_argument("--no-stop", action="store_true", help="keep searching after the gait is reached")
    ap.add_argument("--json", type=Path, required=True, help="results (rewritten after every check)")
    ap.add_argument("--md", type=Path, default=None, help="also write the markdown table here")
    args = ap.parse_args(argv)
    t_prog = time.perf_counter()
    import jax
    import mujoco
    import importlib.metadata as md

    from mjxgait.core._mjx import mjx  # noqa: F401  (quietly)
    from mjxgait.scenario.config import load_config
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods or set(methods) - set(METHODS):
        raise SystemExit(f"error: --methods takes {', '.join(METHODS)}")
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    if args.check_every < 1 or not 0 < args.bands <= N_CORE:
        raise SystemExit(f"error: --check-every >= 1 and 1 <= --bands <= {N_CORE}")
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    base = load_config(args.config, list(args.overrides) + ['optimizer.init="defaults"'])
    pop = args.population or base.optimizer.population
    dev = jax.devices()[0]
    result = {"info": {
        "config": args.config, "overrides": list(args.overrides), "population": pop,
        "methods": methods, "seeds": seeds, "bands_needed": args.bands, "core_bands": list(core_band_names()),
        "check_every": args.check_every, "check_device": args.check_device, "init": "defaults",
        "duration_s": base.duration_s, "fidelity": {"stages_s": list(base.optimizer.fidelity.stages_s),
                                                    "keep": list(base.optimizer.fidelity.keep)},
        "device": str(dev), "device_kind": dev.device_kind, "platform": jax.default_backend(),
        "cpu_count": os.cpu_count(), "host": platform.node(), "jax": jax.__version__,
        "mujoco": mujoco.__version__, "mujoco_mjx": md.version("mujoco-mjx"),
        "run_wall_s": args.run_wall_s, "total_wall_s": args.total_wall_s,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "argv": list(sys.argv[1:] if argv is None else argv)},
        "start_check": None, "runs": []}

    def write():
        result["summary"] = summarise(result["runs"], args.bands)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(clean_json(result), indent=1, allow_nan=False))
        tmp.replace(args.json)
        if args.md:
            args.md.write_text(markdown(result))

    signal.signal(signal.SIGTERM, _interrupt)      # timeout's default signal: write the JSON too
    try:
        write()
        overlap = args.check_device == "cpu" and jax.default_backend() != "cpu"
        log(f"[time_to_gait] check program ({args.check_device}) and the start point (controller defaults)"
            + (", compiled in a thread beside the first run" if overlap else ""))

        def start_check():
            try:
                c = Checker(base, args.check_device)
            except Exception as e:                      # e.g. no CPU backend: check where the search runs
                log(f"[time_to_gait] check on {args.check_device} failed ({type(e).__name__}: {e}); "
                    "checking on the default device")
                c = Checker(base, "default")
            sc = c(c.ex.spec.defaults(free_only=True))
            result["start_check"] = sc
            result["info"]["check_device_used"] = c.device_name
            log(f"[time_to_gait] start point: bands {sc['bands']}/{N_CORE}, fell {sc['fell']} at "
                f"{sc['fall_time_s']} s, first check {sc['check_s']:.1f} s (with compile)")
            return c

        if overlap:             # the CPU compile overlaps the GPU program's compile on the host cores
            from concurrent.futures import ThreadPoolExecutor
            checker = _Deferred(ThreadPoolExecutor(1).submit(start_check))
        else:
            checker = start_check()
            write()
        plan = [(m, s) for s in seeds for m in methods]          # mf0, cma0, mf1, ... : pairs complete first
        for j, (m, s) in enumerate(plan):
            budget = args.run_wall_s
            if args.total_wall_s is not None:
                left = args.total_wall_s - (time.perf_counter() - t_prog)
                share = left / (len(plan) - j)
                budget = share if budget is None else min(budget, share)
                if share < 5.0:
                    result["runs"].append({"method": m, "seed": s, "error": "skipped: no time left"})
                    continue
            run = {"method": m, "seed": s}
            result["runs"].append(run)
            log(f"[time_to_gait] run {j + 1}/{len(plan)}: {m}, seed {s}, population {pop}, budget "
                f"{'none' if budget is None else f'{budget:.0f} s'}")
            try:
                run_one(args.config, args.overrides, m, s, pop, args.generations, checker, args.check_every,
                        args.bands, budget, not args.no_stop, write, log, run)
            except KeyboardInterrupt:
                raise
            except Exception as e:                       # one broken run never loses the others
                run["error"] = f"{type(e).__name__}: {e}"
                log(f"[time_to_gait] run failed: {run['error']}")
            write()
    except KeyboardInterrupt:
        if result["runs"]:
            result["runs"][-1].setdefault("stop_reason", "interrupted")
        result["interrupted"] = True
        log("[time_to_gait] interrupted: writing what was measured")
    result["wall_s_total"] = time.perf_counter() - t_prog
    write()
    print(markdown(result))
    return 0


def main(argv=None) -> int:
    """The measurement (module docstring); the caller has set up the process (jax not yet
    imported: ``mjxgait.cli.common.setup_jax_env``), as scripts/research/gpu/time_to_gait.py does."""
    return _main(argv)
