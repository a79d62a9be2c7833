"""K independent CMA-ES islands evaluated in one batch per generation.

An island is one CMA-ES run (:mod:`mjxgait.search.cmaes`) with its own seed, start mean and
initial step. A generation asks every island
(:func:`~mjxgait.search.cmaes.ask`), evaluates all ``K x pop`` candidates in **one** call of
the fitness function (one batched rollout), and tells every island its own slice
(:func:`~mjxgait.search.cmaes.tell`). Each ask and tell is the same jitted single-island
program, so island ``k`` follows exactly the trajectory of a one-island run with that
island's seed and start (tested bit for bit on an analytic fitness: ``tests/test_islands.py``);
the ask/tell cost is small next to the rollout.

Conventions (as :mod:`mjxgait.search.cmaes`): fitness higher is better; ``theta`` bounded;
``fitness_fn(theta (B, n_free), island (B,) int32) -> (fitness, failed, terms)``: a block of
B candidates (all ``K * pop`` at once, or one device's share: below) and the island each
belongs to, ``island[r] = r // pop`` over the whole batch (the caller gives islands their
own objective by indexing per-island arrays with it). Restarts are per island and keep the
population (evosax's shapes, hence the compiled program, stay fixed): :func:`restart_island`.

Over several devices (a ``mesh``, also one spanning several processes:
:mod:`mjxgait.search.sharding`) the batch is split into contiguous blocks of whole islands,
``K / n_devices`` per device; the asks and tells run in every process on its identical copy
of the states.
"""
from __future__ import annotations

import dataclasses
import functools
import time
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.core.params import ParamSpec
from mjxgait.search import sharding
from mjxgait.search.bounds import _box_maps
from mjxgait.search.cmaes import CMAConfig, GenStats, ask, evaluate, init_state, maybe_restart, strategy, tell


class IslandStart(NamedTuple):
    """One island's start: PRNG ``seed``, initial ``mean (n_free,)`` (bounded; None = the
    spec's free defaults), ``sigma_init`` (fraction of each range) and a ``label``."""

    seed: int
    mean: np.ndarray | None
    sigma_init: float
    label: str = ""


def island_config(cfg: CMAConfig, start: IslandStart) -> CMAConfig:
    """The single-run settings of one island (its seed and initial step; restarts keep the
    population: ``restart_mode="same"``)."""
    return dataclasses.replace(cfg, seed=int(start.seed), sigma_init=float(start.sigma_init),
                               restart_mode="same")


def stack(trees: Sequence):
    """Stack pytrees of identical structure on a new leading axis (island axis)."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def take(tree, k: int):
    """Island ``k``'s slice of a stacked pytree."""
    return jax.tree.map(lambda x: x[k], tree)


def init_islands(spec: ParamSpec, cfg: CMAConfig, starts: Sequence[IslandStart]):
    """``(states, keys)``: the list of every island's :class:`OptState` and
    their PRNG keys ``(K, 2)`` (``PRNGKey(seed_k)``, as :func:`~mjxgait.search.driver.fresh_start`)."""
    states = [init_state(spec, island_config(cfg, s), theta0=s.mean) for s in starts]
    keys = jnp.stack([jax.random.PRNGKey(int(s.seed)) for s in starts])
    return states, keys


def split_keys(keys):
    """``(keys, subkeys)``: every island's ``key, sub = split(key)`` (the driver's per-generation split)."""
    both = jax.vmap(jax.random.split)(keys)
    return both[:, 0], both[:, 1]


def make_island_generation(fitness_fn: Callable, spec: ParamSpec, cfg: CMAConfig, n_islands: int,
                           population: int | None = None, mesh=None):
    """``generation(states, subkeys (K, 2)) -> (states, stats)``: ``states`` and ``stats`` are
    lists of K per-island :class:`OptState` / :class:`GenStats` (``stats[k].theta (pop,
    n_free)``, ...). ``fitness_fn`` sees all ``K * pop`` candidates at once (module
    docstring), in blocks of ``cfg.chunk`` when set; with ``mesh`` (1-D, axis ``"pop"``, its
    size dividing K) each device evaluates its block of whole islands.

    Every island's ask and tell is one call of the same jitted single-island program (and
    the evaluation one call over the whole batch), so an island's arithmetic cannot depend on
    K or on its place: a program that maps over islands inside one XLA computation was seen
    to round differently from the single-run program (CPU, ``lax.map``). The cost is 2K + 2
    small dispatches per generation. ``generation.timing`` holds the last generation's
    ``ask_s``, ``evaluate_s`` (the batched rollout and scoring) and ``tell_s`` [s] (each part
    waited for: three host synchronisations per generation)."""
    K, pop = int(n_islands), int(population or cfg.population)
    es, params = strategy(cfg, spec.n_free, pop)
    lo, hi = jnp.asarray(spec.lower()), jnp.asarray(spec.upper())
    box, _ = _box_maps(cfg.bounds, lo, hi)
    if mesh is not None and mesh.size > 1 and K % mesh.size:
        raise ValueError(f"{K} islands do not split over the {mesh.size} devices: use a multiple of {mesh.size}")
    mesh = mesh if mesh is not None and mesh.size > 1 else None
    evaluate_all = functools.partial(evaluate, lambda a: fitness_fn(*a), chunk=cfg.chunk, per_candidate=False)
    ask_j = jax.jit(lambda st, key: _asked(es, params, box, st, key))
    tell_j = jax.jit(lambda st, a, f, fl, tm: tell(es, params, box, st, a[0], a[1], a[2], f, fl, tm, a[3]))
    batch = sharding.jit_sharded(lambda th, isl: evaluate_all((th, isl)), mesh, n_args=2)
    island = jnp.repeat(jnp.arange(K, dtype=jnp.int32), pop)

    cut = lambda x: tuple(x[k * pop:(k + 1) * pop] for k in range(K))    # noqa: E731
    split_j = jax.jit(lambda fit, failed, terms: (cut(fit), cut(failed), {n: cut(v) for n, v in terms.items()}))

    def eval_j(thetas):
        return split_j(*batch(jnp.concatenate(thetas), island))

    def generation(states, subkeys):
        t0 = time.perf_counter()
        asked = jax.block_until_ready([ask_j(states[k], subkeys[k]) for k in range(K)])
        t1 = time.perf_counter()
        fit, failed, terms = jax.block_until_ready(eval_j(tuple(a[2] for a in asked)))
        t2 = time.perf_counter()
        out = jax.block_until_ready([tell_j(states[k], asked[k], fit[k], failed[k],
                                            {n: v[k] for n, v in terms.items()}) for k in range(K)])
        generation.timing = dict(ask_s=t1 - t0, evaluate_s=t2 - t1, tell_s=time.perf_counter() - t2)
        return [o[0] for o in out], [o[1] for o in out]

    generation.population, generation.n_islands, generation.mesh = pop, K, mesh
    return generation


def _asked(es, params, box, state, key):
    z, es_asked, k_tell = ask(es, params, state, key)
    return es_asked, z, box(z), k_tell


def fresh_counters(cfg: CMAConfig) -> dict:
    """One island's restart counters (as the single-run driver's)."""
    return dict(restart=0, population=int(cfg.population), local_best=-float("inf"), stall=0)


def restart_island(states, k: int, stats_k: GenStats, counters: dict, spec: ParamSpec, cfg_k: CMAConfig,
                   base_mean) -> tuple:
    """The single run's restart rule (:func:`~mjxgait.search.cmaes.maybe_restart`) for island
    ``k`` after a generation (``stats_k`` its host stats): on a restart its state is a fresh
    one with the same population, carrying its best so far. Returns (states, counters)."""
    one, counters = maybe_restart(states[k], stats_k, counters, spec, cfg_k, base_mean)
    return states[:k] + [one] + states[k + 1:], counters
