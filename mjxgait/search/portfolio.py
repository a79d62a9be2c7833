"""The portfolio driver: K CMA-ES islands (:mod:`mjxgait.search.islands`) generation by
generation, each island's restarts, a best that is real, checkpoints that chain across
calls, and a wall-clock budget per call. It writes one file, the checkpoint; the shells
(:mod:`mjxgait.cli.portfolio`) write the rest from the returned result.

A best that is real. After every generation each island's best candidate in the batch is
*proposed* when its in-batch fitness beats the island's verified best. Every
``verify_every`` generations (and before the call ends) the proposals are re-evaluated by
``verify_fn(theta (K, n_free), mask (K,) bool) -> score (K,)`` outside the search batch
(the scenario layer: alone, and under the scenario set). A proposal *reproduces* when its
verified score is finite and at least its batch score minus ``verify_tol``; only then, and
only if the verified score beats the island's best, does it become the island's best,
reported with its verified score. Without ``verify_fn`` the batch score is taken as it is.
The share of proposals that reproduce is in the result.

Chaining. The checkpoint holds every island's evosax state, PRNG key, restart counters,
best, pending proposal, the history rows and one record per call: ``device``, ``wall_s``,
``generations``, ``compile_s`` (the call's first generation, compile included),
``generation_s`` (the others), within them ``ask_s`` / ``evaluate_s`` (the batched rollout and
scoring) / ``tell_s``, ``verify_s``, ``host_s`` (restart rule, proposals, history),
``checkpoint_s``, ``sim_s`` (simulated seconds computed) and ``sim_s_per_s`` (over the
generations after the first). A call resumed from it continues bit-identically to an
unbroken run on the same machine (tested), on any device.
"""
from __future__ import annotations

import json
import math
import time
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.core.params import ParamSpec
from mjxgait.search.checkpoint import CheckpointError, _savez_atomic
from mjxgait.search.cmaes import CMAConfig, _strong
from mjxgait.search import islands as isl
from mjxgait.search.distributed import agree, is_leader

#: Columns of the portfolio history (one row per island per generation).
PORTFOLIO_COLUMNS = ("generation", "island", "best", "mean", "n_failed", "sigma", "wall_s",
                     "batch_best_so_far", "verified_best", "restart", "sim_s")


class PortfolioResult(NamedTuple):
    """``islands``: one dict per island (``label``, ``seed``, ``best_theta`` (list, the
    verified best; None before one), ``best_score`` (verified), ``best_batch_score``,
    ``best_generation``, ``restarts``, ``proposed``, ``reproduced``); ``history (rows,
    len(PORTFOLIO_COLUMNS))``; ``generations`` done in all calls; ``stop_reason``
    (generations | wall_time | budget); ``calls``: one record per call; ``states``/``keys``:
    every island's optimiser state (a list) and the keys ``(K, 2)``; ``last``: the last generation's population
    (``theta (K, pop, n)``, ``fitness (K, pop)``, ``failed``), None if none ran in this call."""

    islands: list
    history: np.ndarray
    generations: int
    stop_reason: str
    calls: list
    states: object
    keys: object
    last: dict | None


def fingerprint(cfg: CMAConfig, starts: Sequence[isl.IslandStart], extra: dict | None = None) -> dict:
    """What a resume must match: the CMA settings (without length, chunk, devices, wall
    time), the islands' seeds, steps and labels, and ``extra`` (the caller's: config, scenarios)."""
    return dict(cma=cfg.fingerprint(), islands=[[int(s.seed), float(s.sigma_init), s.label] for s in starts],
                extra=extra or {})


def _fresh_meta(spec: ParamSpec, cfg: CMAConfig, starts, fp: dict) -> dict:
    base = [(spec.defaults(free_only=True) if s.mean is None else np.asarray(s.mean, np.float32)) for s in starts]
    return dict(generation=0, wall_s=0.0, evaluations=0, fingerprint=fp, free_names=list(spec.free_names),
                calls=[], base_means=[[float(x) for x in b] for b in base],
                islands=[dict(isl.fresh_counters(cfg), label=s.label, seed=int(s.seed), best_theta=None,
                              best_score=-math.inf, best_batch_score=-math.inf, best_generation=0,
                              proposed=0, reproduced=0, pending=None) for s in starts])


def save(path, states, keys, meta: dict, history) -> None:
    """The checkpoint (npz, written atomically): state leaves, keys, meta (JSON), history."""
    arrays = {f"leaf_{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(isl.stack(states)))}
    arrays.update(keys=np.asarray(keys), meta=np.array(json.dumps(meta)),
                  history=np.asarray(history, np.float64).reshape(-1, len(PORTFOLIO_COLUMNS)))
    _savez_atomic(path, arrays)


def load(path, template_states):
    """``(states, keys, meta, history)`` of a checkpoint written by :func:`save`, in the
    structure of ``template_states``; :class:`CheckpointError` if unreadable or mismatched."""
    try:
        with np.load(path) as f:
            meta = json.loads(str(f["meta"]))
            tmpl, treedef = jax.tree.flatten(isl.stack(template_states))
            leaves = [np.asarray(f[f"leaf_{i}"]) for i in range(len(tmpl))]
            keys, history = jnp.asarray(f["keys"]), np.array(f["history"])
    except Exception as e:          # BadZipFile, EOFError, OSError, KeyError, JSON errors
        raise CheckpointError(f"portfolio checkpoint {path} is unreadable ({type(e).__name__}: {e})") from None
    for a, b in zip(leaves, tmpl):
        if a.shape != b.shape or a.dtype != b.dtype:
            raise CheckpointError(f"portfolio checkpoint {path} does not match this portfolio's state shapes")
    stacked = jax.tree.unflatten(treedef, leaves)
    states = [_strong(isl.take(stacked, k)) for k in range(len(template_states))]
    return states, keys, meta, history


def _device() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"


def run_portfolio(fitness_fn: Callable, spec: ParamSpec, cfg: CMAConfig, starts: Sequence[isl.IslandStart], *,
                  verify_fn: Callable | None = None, verify_every: int = 1, verify_tol: float = 0.0,
                  checkpoint=None, resume: bool = False, budget_s: float | None = None,
                  fingerprint_extra: dict | None = None, on_generation: Callable | None = None,
                  mesh=None) -> PortfolioResult:
    """Run the portfolio to ``cfg.generations`` generations in all, or until this call's
    ``budget_s`` [s] would be passed by one more generation (then ``stop_reason="budget"``);
    ``cfg.max_wall_s`` stops after the generation that passes it. ``checkpoint``: the npz path
    written after every generation and at the end (``resume=True``: continue from it).
    ``on_generation(info dict)`` gets the generation number, the host stats and timings.
    ``mesh``: the devices the islands are split over (default ``cfg.mesh()``, from
    ``cfg.devices``; across processes every process's: :mod:`mjxgait.search.distributed`);
    only process 0 writes the checkpoint."""
    K = len(starts)
    fp = fingerprint(cfg, starts, fingerprint_extra)
    states, keys = isl.init_islands(spec, cfg, starts)
    meta, history = _fresh_meta(spec, cfg, starts, fp), []
    if resume:
        states, keys, meta, history = load(checkpoint, states)
        if meta.get("fingerprint") != json.loads(json.dumps(fp)) or meta.get("free_names") != list(spec.free_names):
            raise CheckpointError(f"portfolio checkpoint {checkpoint} was written with other settings")
        history = [list(r) for r in history]
    cfgs = [isl.island_config(cfg, s) for s in starts]
    gen = isl.make_island_generation(fitness_fn, spec, cfg, K, mesh=cfg.mesh() if mesh is None else mesh)
    checkpoint_w = checkpoint if is_leader() else None       # several processes: process 0 writes
    t0 = time.perf_counter()
    wall0 = float(meta["wall_s"])
    call = dict(device=_device(), devices=1 if gen.mesh is None else gen.mesh.size, processes=jax.process_count(),
                generations=0, wall_s=0.0, compile_s=0.0, generation_s=0.0,
                verify_s=0.0, host_s=0.0, checkpoint_s=0.0, sim_s=0.0, candidates=K * gen.population, resumed=bool(resume))
    stop, last, t_gen, steady_sim = "generations", None, None, 0.0

    def verify_pending():
        pend = [m["pending"] for m in meta["islands"]]
        if not any(p is not None for p in pend):
            return
        tv = time.perf_counter()
        mask = np.array([p is not None for p in pend])
        theta = np.stack([np.asarray(p["theta"], np.float32) if p is not None else spec.defaults(free_only=True)
                          for p in pend])
        score = np.full(K, np.nan) if verify_fn is None else np.asarray(verify_fn(jnp.asarray(theta), jnp.asarray(mask)),
                                                                       np.float64)
        for k, p in enumerate(pend):
            if p is None:
                continue
            m = meta["islands"][k]
            v = p["batch_score"] if verify_fn is None else float(score[k])
            m["proposed"] += 1
            if np.isfinite(v) and v >= p["batch_score"] - verify_tol:
                m["reproduced"] += 1
                if v > m["best_score"]:
                    m.update(best_theta=p["theta"], best_score=v, best_batch_score=p["batch_score"],
                             best_generation=p["generation"])
            m["pending"] = None
        call["verify_s"] += time.perf_counter() - tv

    while meta["generation"] < cfg.generations:
        elapsed = time.perf_counter() - t0
        if agree(budget_s is not None and t_gen is not None and elapsed + 1.5 * t_gen > budget_s):
            stop = "budget"
            break
        keys, sub = isl.split_keys(keys)
        tg = time.perf_counter()
        states, stats = gen(states, sub)
        s = jax.device_get(stats)
        dt = time.perf_counter() - tg
        if call["generations"] == 0:
            call["compile_s"] = dt
        else:
            call["generation_s"] += dt
            t_gen = dt
            for part, v in gen.timing.items():
                call[part] = call.get(part, 0.0) + v
        th, v0 = time.perf_counter(), call["verify_s"]
        g = meta["generation"] + 1
        sim_s = float(sum(np.sum(x.terms["sim_s"]) for x in s)) if "sim_s" in s[0].terms else float("nan")
        meta.update(generation=g, evaluations=meta["evaluations"] + K * gen.population)
        for k in range(K):
            m, sk = meta["islands"][k], s[k]
            if np.isfinite(sk.best) and sk.best > max(m["best_score"], (m["pending"] or {}).get("batch_score", -math.inf)):
                i = int(np.nanargmax(np.where(sk.failed, -np.inf, sk.fitness)))
                m["pending"] = dict(theta=[float(x) for x in sk.theta[i]], batch_score=float(sk.best), generation=g)
            counters = {c: m[c] for c in ("restart", "population", "local_best", "stall")}
            states, counters = isl.restart_island(states, k, sk, counters, spec, cfgs[k],
                                                  np.asarray(meta["base_means"][k], np.float32))
            m.update(counters)
        if g % max(1, verify_every) == 0:
            verify_pending()
        wall = wall0 + time.perf_counter() - t0
        for k in range(K):
            sk, m = s[k], meta["islands"][k]
            history.append([g, k, float(sk.best), float(sk.mean), int(sk.n_failed), float(sk.sigma), wall,
                            float(sk.best_fitness), m["best_score"], m["restart"],
                            float(np.sum(sk.terms["sim_s"])) if "sim_s" in sk.terms else float("nan")])
        call["generations"] += 1
        call["sim_s"] += sim_s if np.isfinite(sim_s) else 0.0
        steady_sim += (sim_s if np.isfinite(sim_s) else 0.0) if call["generations"] > 1 else 0.0
        meta["wall_s"] = wall
        last = dict(theta=np.stack([x.theta for x in s]), fitness=np.stack([x.fitness for x in s]),
                    failed=np.stack([x.failed for x in s]),
                    terms={n: np.stack([x.terms[n] for x in s]) for n in s[0].terms})
        if on_generation is not None:
            on_generation(dict(generation=g, stats=s, seconds=dt, islands=meta["islands"]))
        call["host_s"] += time.perf_counter() - th - (call["verify_s"] - v0)
        tc = time.perf_counter()
        call["wall_s"] = tc - t0
        if checkpoint_w is not None:
            save(checkpoint_w, states, keys, dict(meta, calls=meta["calls"] + [call]), history)
        call["checkpoint_s"] += time.perf_counter() - tc
        if agree(bool(cfg.max_wall_s) and time.perf_counter() - t0 >= cfg.max_wall_s):
            stop = "wall_time"
            break
    verify_pending()
    call["wall_s"] = time.perf_counter() - t0
    run_s = call["generation_s"]              # the generations after the first (which compiles)
    call["sim_s_per_s"] = steady_sim / run_s if run_s > 0 else None
    meta["wall_s"] = wall0 + call["wall_s"]
    meta["calls"] = meta["calls"] + [call]
    if checkpoint_w is not None:
        save(checkpoint_w, states, keys, meta, history)
    out = [{k: v for k, v in m.items() if k not in ("pending", "local_best", "stall", "population")}
           for m in meta["islands"]]
    return PortfolioResult(out, np.asarray(history, np.float64).reshape(-1, len(PORTFOLIO_COLUMNS)),
                           meta["generation"], stop, meta["calls"], states, keys, last)
