"""A config's portfolio problem: its islands, scenarios and per-island objectives as data in
one batch, and the search and verification functions the portfolio driver
(:mod:`mjxgait.search.portfolio`) gets.

Batch layout. ``theta (K * pop, n_free)``, candidate ``r`` of island ``r // pop``; each
candidate runs its S scenarios (:mod:`mjxgait.scenario.scenarios`). Every rollout row carries
its inputs in one vector: the full controller parameters, its scenario row and its island's
objective (the weights of :attr:`PortfolioProblem.terms`, ``target_speed``, ``speed_band``),
so one compiled program serves every island, scenario and objective. The rollout runs through
the multi-fidelity stages (:func:`mjxgait.search.fidelity.staged`) with the islands ranked
and cut separately (``groups = K``): each island keeps its own best ``keep_i`` of its
population at every stage; with no stages it is one full evaluation.

Island overrides (``optimizer.island_overrides``, tables cycled over the islands) may set
only keys that leave the compiled shapes alone (:data:`ISLAND_KEYS`); an island's seed is
``seed + k``.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.analysis.objectives import ObjectiveRows
from mjxgait.body import sim
from mjxgait.core.errors import ConfigError
from mjxgait.scenario import scenarios as scn
from mjxgait.scenario.experiment import Experiment
from mjxgait.search.fidelity import active_stages, stage_bounds, stage_sizes, staged
from mjxgait.search.islands import IslandStart

#: What an ``optimizer.island_overrides`` table may set.
ISLAND_KEYS = ("label", "init", "sigma_init", "target_speed", "speed_band", "weights")


class PortfolioProblem(NamedTuple):
    """``starts``: one :class:`IslandStart` per island; ``terms``: the objective terms any
    island weighs; ``objectives (K, len(terms) + 3)``: each island's weights, target speed,
    speed band; ``scenario_names (S,)``, ``scenario_rows (S, len(SCENARIO_FIELDS))``;
    ``fitness_fn(theta (B, n_free), island (B,)) -> (fitness, failed, terms)`` (the search
    batch, or one device's block of whole islands: :mod:`mjxgait.search.islands`);
    ``verify_fn(theta (K, n_free), mask (K,)) -> score (K,)`` (each proposal re-evaluated
    outside the search batch: see :func:`make_verify`)."""

    starts: list
    terms: tuple
    objectives: np.ndarray
    scenario_names: tuple
    scenario_rows: np.ndarray
    fitness_fn: Callable
    verify_fn: Callable


def island_plan(ex: Experiment, load: Callable | None = None) -> tuple[list, tuple, np.ndarray]:
    """``(starts, terms, objectives)`` of ``optimizer.islands`` and ``island_overrides``
    (module docstring); ``load(spec, path)`` reads a parameter file (``.json`` or SCONE's
    ``.par``). ConfigError names a bad override."""
    cfg, o = ex.cfg, ex.cfg.objective
    K, tables = cfg.optimizer.islands, cfg.optimizer.island_overrides
    load = load or (lambda spec, path: spec.load(path))
    for i, t in enumerate(tables):
        bad = [k for k in t if k not in ISLAND_KEYS]
        if bad:
            raise ConfigError(f"optimizer.island_overrides[{i}].{bad[0]}: not an island key (allowed: "
                              f"{', '.join(ISLAND_KEYS)}); keys such as population, duration_s or the "
                              f"model would change the compiled program, which every island shares")
    per = [dict(tables[k % len(tables)]) if tables else {} for k in range(K)]
    weights = [dict(o.weights, **dict(p.get("weights", {}))) for p in per]
    terms = tuple(sorted({n for w in weights for n, v in w.items() if v}))
    from mjxgait.analysis.objectives import TERMS
    unknown = sorted({n for w in weights for n in w} - set(TERMS))
    if unknown:
        raise ConfigError(f"optimizer.island_overrides: unknown objective terms {unknown}")
    starts, objs = [], []
    for k, p in enumerate(per):
        init = p.get("init", "shipped" if cfg.optimizer.init == "shipped" else "defaults")
        try:
            mean = None if init == "defaults" else (ex.initial_theta() if init == "shipped" else load(ex.spec, init))
        except (OSError, ValueError) as e:
            raise ConfigError(f"optimizer.island_overrides: init {init!r}: {e}") from None
        sigma = p.get("sigma_init", cfg.optimizer.sigma_init)
        band = tuple(p.get("speed_band", o.speed_band))
        ts = p.get("target_speed", o.target_speed)
        if not (isinstance(sigma, (int, float)) and sigma > 0 and isinstance(ts, (int, float))
                and len(band) == 2 and band[0] <= band[1]):
            raise ConfigError(f"optimizer.island_overrides[{k % max(len(tables), 1)}]: sigma_init > 0, a "
                              f"number target_speed and speed_band [lo, hi] needed")
        label = p.get("label", f"{init}@{ts:g}" if tables else str(init))
        starts.append(IslandStart(cfg.seed + k, mean, float(sigma), f"{k}:{label}"))
        objs.append([float(weights[k].get(n, 0.0)) for n in terms] + [float(ts), float(band[0]), float(band[1])])
    return starts, terms, np.asarray(objs, np.float32)


def _rows_objective(x, n_lead: int, terms: tuple) -> ObjectiveRows:
    """The objective part of input vectors ``x (..., n)`` after ``n_lead`` entries, flattened."""
    ob = x[..., n_lead:].reshape(-1, len(terms) + 3)
    return ObjectiveRows({n: ob[:, j] for j, n in enumerate(terms)}, ob[:, -3], ob[:, -2:])


def block_score(ex: Experiment, terms: tuple, S: int, *, stages=(), keep=(), groups: int = 1):
    """``f(X (B, S, n_in)) -> (fitness (B,), terms {k: (B,)})``: B candidates, each with its
    S scenario rows of inputs (parameters, scenario, objective: module docstring), through
    the stages (none: one full rollout); jit-traceable."""
    gm, ctrl, cfg = ex.gm, ex.ctrl, ex.sim_cfg
    n_all, n_sc = ex.spec.n_all, len(sim.SCENARIO_FIELDS)
    n_lead = n_all + n_sc
    o = ex.cfg.scenarios
    rdt, skip0 = cfg.record_dt, float(ex.cfg.objective.skip_s)
    flat = lambda t: jax.tree.map(lambda a: a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:]), t)  # noqa: E731

    def start(xb):
        return jax.vmap(lambda x: sim.rollout_start(gm, ctrl, cfg, x[:n_all], scen=x[n_all:n_lead]))(xb)

    def advance(xb, cb, n):
        def one(x, c):
            c, (tr, _, _) = sim.rollout_advance(gm, ctrl, cfg, x[:n_all], c, n, scen=x[n_all:n_lead])
            return c, tr
        cb, tr = jax.vmap(one)(xb, cb)                      # tr leaves (S, n, ...)
        return cb, jax.tree.map(lambda a: jnp.moveaxis(a, 0, 1), tr)   # time first, as staged wants

    def score(carry, traj, n, last, xb):
        c = flat(carry)
        metrics = jax.vmap(lambda ci: sim.rollout_metrics(gm, cfg, ci))(c)
        res = sim.RolloutResult(flat(jax.tree.map(lambda a: jnp.moveaxis(a, 2, 1), traj)), {}, metrics, None)
        fit, t = ex.score(res, skip_s=None if last else min(skip0, 0.25 * n * rdt),
                          obj=_rows_objective(xb, n_lead, terms))
        failed = t.pop("failed") > 0
        red, red_failed = scn.reduce_scores(fit.reshape(-1, S).T, failed.reshape(-1, S).T, o.reduce,
                                            o.nominal_weight)
        t = scn.reduce_terms(t, S)
        t["failed"] = red_failed.astype(jnp.float32)
        return red, t

    def f(X):
        B = X.shape[0]
        fid_bounds = stage_bounds(stages, cfg.duration_s, rdt)
        sizes = tuple(groups * s for s in stage_sizes(B // groups, keep)) if stages else (B,)
        fit, t = staged(X, start=start, advance=advance, score=score,
                        alive=lambda c: jnp.all(c.alive, axis=1), bounds=fid_bounds, sizes=sizes,
                        record_dt=rdt, groups=groups)
        t["sim_s"] = t["sim_s"] * S
        return fit, t

    return f


def inputs(ex: Experiment, theta, objectives, rows) -> jax.Array:
    """``X (B, S, n_in)``: candidates ``theta (B, n_free)`` with their objectives ``(B, T + 3)``
    and the scenario rows ``(S, n_sc)``."""
    P = ex.expand(jnp.asarray(theta, jnp.float32))
    B, S = P.shape[0], rows.shape[0]
    rows = jnp.asarray(rows, jnp.float32)
    return jnp.concatenate([jnp.broadcast_to(P[:, None], (B, S, P.shape[1])),
                            jnp.broadcast_to(rows[None], (B, S, rows.shape[1])),
                            jnp.broadcast_to(jnp.asarray(objectives, jnp.float32)[:, None],
                                             (B, S, objectives.shape[1]))], axis=2)


def make_verify(ex: Experiment, terms: tuple, objectives: np.ndarray, rows: np.ndarray, *,
                alone: bool = True) -> Callable:
    """``verify(theta (K, n_free), mask (K,)) -> score (K,)``: every proposal (``mask``) is
    re-simulated outside the search batch with its island's objective, full length, no
    stages. ``alone`` (``optimizer.verify_alone``): one proposal at a time (``lax.map``; a
    masked-out island costs nothing, ``lax.cond``), its S scenarios in a batch of their own,
    so a score that held only in the search batch's rounding does not survive; else all K
    proposals in one batch of ``K x S`` rows (one rollout's latency on a GPU instead of K).
    NaN where masked out or failed."""
    S = rows.shape[0]
    one = block_score(ex, terms, S)
    objs = jnp.asarray(objectives, jnp.float32)

    def verify(theta, mask):
        theta = jnp.asarray(theta, jnp.float32)
        if not alone:
            return jnp.where(mask, one(inputs(ex, theta, objs, rows))[0], jnp.nan)

        def body(a):
            th, ob, m = a
            return jax.lax.cond(m, lambda: one(inputs(ex, th[None], ob[None], rows))[0][0],
                                lambda: jnp.float32(jnp.nan))
        return jax.lax.map(body, (theta, objs, mask))

    return jax.jit(verify)


def build_portfolio(ex: Experiment, load: Callable | None = None) -> PortfolioProblem:
    """The :class:`PortfolioProblem` of an experiment (``load``: as :func:`island_plan`)."""
    cfg = ex.cfg
    scn.check_tables(cfg.scenarios.extra)
    if cfg.objective.robust_starts > 1:
        raise ConfigError("objective.robust_starts > 1: in a portfolio, give the starts as scenarios "
                          "(scenarios.extra = [{speed_offset = ...}, ...])")
    starts, terms, objectives = island_plan(ex, load)
    d0 = sim.initial_data(ex.gm, ex.sim_cfg)
    names, rows = scn.scenario_rows(cfg, np.asarray(ex.gm.mj_model.opt.gravity),
                                    float(np.asarray(d0.qvel)[ex.gm.pelvis_qvel[0]]))
    fid = cfg.optimizer.fidelity
    stages, keep = active_stages(fid.stages_s, fid.keep, cfg.duration_s)
    K, pop = len(starts), cfg.optimizer.population
    if stages and any(np.ceil(k * pop) < 1 for k in keep):
        raise ConfigError("optimizer.fidelity.keep leaves no candidate of an island")
    objs = jnp.asarray(objectives)                                       # (K, T + 3)

    def fitness_fn(theta, island):
        """A block of whole islands (all K, or one device's share): ``theta (B, n_free)``,
        ``island (B,)`` the island of each candidate."""
        score = block_score(ex, terms, rows.shape[0], stages=stages, keep=keep, groups=theta.shape[0] // pop)
        fit, t = score(inputs(ex, theta, objs[island], rows))
        return fit, t.pop("failed") > 0, t

    return PortfolioProblem(starts, terms, objectives, names, rows, fitness_fn,
                            make_verify(ex, terms, objectives, rows, alone=cfg.optimizer.verify_alone))
