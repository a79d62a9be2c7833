"""Bounded CMA-ES (evosax) as a pure jitted generation, and its restart rule.

Conventions
- ``theta``: free parameter vector ``(n_free,)`` inside the box ``[lower, upper]`` of a
  :class:`~mjxgait.core.params.ParamSpec`. CMA-ES works on an unbounded ``z`` with
  ``theta = lower + (upper - lower) * b(z)`` (:mod:`mjxgait.search.bounds`), so every
  candidate respects the bounds by construction. ``bounds="reflect"`` (default): ``b`` is
  the triangle wave (z the normalised box position mirrored at the bounds; ``sigma_init`` a
  fraction of each range). ``bounds="sigmoid"`` is smooth but flat far from the centre;
  reflection has no plateau (docs/design-notes.md, ``search.cmaes``).
- Fitness: **higher is better**; evosax minimises, so it is told ``-fitness``.
  ``fitness_fn(theta (pop, n_free)) -> fitness (pop,)`` or ``-> (fitness (pop,), failed
  (pop,) bool)`` or ``-> (fitness, failed, terms)`` with ``terms`` a dict of per-candidate
  ``(pop,)`` arrays (objective terms, in :attr:`GenStats.terms`). NaN/inf or ``failed``
  marks a failed candidate: it gets the worst *finite* fitness of its generation (ranked
  last by CMA-ES) and can never become the best. A generation in which every candidate
  fails leaves the CMA state untouched (only the PRNG key advances).
- Restarts (:func:`next_restart`): after a generation, if ``sigma < tol_sigma`` (collapse)
  or the best of the current restart has not improved by more than ``tol_fun`` for
  ``stall_generations`` generations, CMA-ES restarts (at most ``restarts`` times) from
  ``restart_from`` with a fresh ``sigma_init``; ``restart_mode="ipop"`` doubles the
  population (Auger & Hansen 2005; one new compile per population size), ``"same"`` keeps
  it. The best-so-far is carried across restarts.
"""
from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from evosax.algorithms import CMA_ES, Sep_CMA_ES
from jax.sharding import Mesh

from mjxgait.core.batching import check_divisible, map_chunked
from mjxgait.core.params import ParamSpec
from mjxgait.core.schema import ConfigSchema, OptimizerSection, default_of
from mjxgait.search import sharding
from mjxgait.search.bounds import _box_maps


def _opt(name: str):
    """The schema's default of ``optimizer.<name>``."""
    return default_of(OptimizerSection, name)


@dataclass(frozen=True)
class CMAConfig:
    """CMA-ES settings (hashable). The fields that are config keys (``[optimizer]``, and the
    top-level ``seed``) default to the schema's values (:mod:`mjxgait.core.schema`);
    :meth:`from_section` builds one from a config. ``stall_generations=None`` -> ``10 +
    ceil(30 n / population)`` (Hansen's TolHistFun horizon). ``init_margin``: the initial
    mean's normalised position is clipped into ``[m, 1 - m]`` so a default on a bound still
    lets the search move. ``chunk``: evaluate the population in blocks of this many
    candidates with ``lax.map`` (bounded memory; :func:`mjxgait.core.batching.map_chunked`);
    None = all at once. evosax's recombination weights are the fixed log weights over the
    best half, so no elite-ratio knob is exposed. ``devices``: evaluate the population
    sharded over this many local devices (:mod:`mjxgait.search.sharding`); None or 1 = one
    device (the default); 0 = all local devices. Not part of :meth:`fingerprint`, so a
    resumed run may use another device count. ``max_wall_s`` > 0: stop normally (with
    outputs) once the run's wall time [s] passes it (0 or None = no limit)."""

    population: int = _opt("population")
    generations: int = _opt("generations")
    sigma_init: float = _opt("sigma_init")     # fraction of each range ("reflect"), z units ("sigmoid")
    bounds: str = _opt("bounds")               # "reflect" | "sigmoid" (see module docstring)
    strategy: str = _opt("strategy")           # "cma" | "sep_cma"
    restarts: int = _opt("restarts")           # maximum number of restarts
    restart_mode: str = "ipop"       # "ipop" (double population) | "same"
    restart_from: str = "init"       # "init" (initial mean) | "best" | "random" (uniform in box)
    max_population: int | None = None
    seed: int = default_of(ConfigSchema, "seed")
    tol_sigma: float = 1e-6
    tol_fun: float = 1e-9
    stall_generations: int | None = None
    init_margin: float = 0.02
    chunk: int | None = None
    target: float | None = None      # stop once best_so_far >= target
    max_wall_s: float | None = _opt("max_wall_s")   # > 0: stop (normally, with outputs) after this wall time
    devices: int | None = _opt("devices")           # None/1 = one device; 0 = all local devices; N = N local

    @classmethod
    def from_section(cls, optimizer: OptimizerSection, *, seed: int, chunk: int = 0, **over) -> CMAConfig:
        """The settings of a config's ``[optimizer]`` section, its ``seed`` and ``sim.chunk``
        (0 = the whole population at once); ``over`` replaces fields (e.g. ``generations``)."""
        o = optimizer
        kw = dict(population=o.population, generations=o.generations, sigma_init=o.sigma_init,
                  bounds=o.bounds, strategy=o.strategy, restarts=o.restarts, seed=seed,
                  chunk=chunk or None, devices=o.devices, max_wall_s=o.max_wall_s or None)
        return cls(**{**kw, **over})

    def __post_init__(self):
        if self.strategy not in ("cma", "sep_cma"):
            raise ValueError(f"CMAConfig.strategy must be 'cma' or 'sep_cma', got {self.strategy!r}")
        if self.bounds not in ("reflect", "sigmoid"):
            raise ValueError(f"CMAConfig.bounds must be 'reflect' or 'sigmoid', got {self.bounds!r}")
        if self.restart_mode not in ("ipop", "same"):
            raise ValueError(f"CMAConfig.restart_mode must be 'ipop' or 'same', got {self.restart_mode!r}")
        if self.restart_from not in ("init", "best", "random"):
            raise ValueError(f"CMAConfig.restart_from must be init|best|random, got {self.restart_from!r}")
        if self.population < 4 or self.generations < 0 or self.restarts < 0:
            raise ValueError("CMAConfig: need population >= 4, generations >= 0, restarts >= 0")
        if not (self.sigma_init > 0 and 0 <= self.init_margin < 0.5):
            raise ValueError("CMAConfig: need sigma_init > 0 and 0 <= init_margin < 0.5")
        if self.chunk is not None and self.chunk < 1:
            raise ValueError("CMAConfig.chunk must be >= 1 or None")
        if self.devices is not None:
            if isinstance(self.devices, bool) or not isinstance(self.devices, (int, np.integer)) or self.devices < 0:
                raise ValueError(f"CMAConfig.devices must be None or an integer >= 0, got {self.devices!r}")
            self._check_divisible(int(self.devices))

    def _check_divisible(self, n_devices: int) -> None:
        check_divisible(self.population, n_devices, "population")
        if self.max_population is not None:
            check_divisible(self.max_population, n_devices, "max_population")

    def resolve_devices(self) -> list:
        """The local devices the population is sharded over (one entry = no sharding); ValueError
        if more are asked for than exist or the population (or ``max_population``) does not split."""
        devs = sharding.resolve_devices(self.devices)
        self._check_divisible(len(devs))
        return devs

    def mesh(self) -> Mesh | None:
        """1-D mesh (axis ``"pop"``) over :meth:`resolve_devices`, or None for one device."""
        return sharding.population_mesh(self.resolve_devices())

    def stall_horizon(self, n_free: int, population: int) -> int:
        """Generations without improvement that trigger a restart."""
        if self.stall_generations is not None:
            return int(self.stall_generations)
        return 10 + math.ceil(30 * n_free / population)

    def fingerprint(self) -> dict:
        """Fields that must match for a resume (length, target, chunk, devices, max_wall_s may change)."""
        return {k: v for k, v in asdict(self).items() if k not in ("generations", "target", "chunk", "devices",
                                                                 "max_wall_s")}


class OptState(NamedTuple):
    """Optimiser state (a pytree). ``es``: evosax state in z space; ``best_theta (n_free,)``
    bounded best over the whole run (NaN before any success); ``best_fitness ()`` (-inf)."""

    es: Any
    best_theta: jax.Array
    best_fitness: jax.Array


class GenStats(NamedTuple):
    """Per-generation summary. ``best``: max finite fitness this generation (-inf if all
    failed); ``mean``: mean of the finite fitnesses (NaN if none); ``n_failed``; ``best_theta``
    ``(n_free,)`` / ``best_fitness``: best so far (bounded); ``sigma``: CMA step size (z units);
    ``center (n_free,)``: distribution mean mapped into the box. The generation's population:
    ``theta (pop, n_free)`` (bounded candidates), ``fitness (pop,)`` as the fitness function
    returned it (NaN/inf where it failed), ``failed (pop,)`` bool and ``terms`` (dict of
    ``(pop,)``, empty unless the fitness function returns terms)."""

    best: jax.Array
    mean: jax.Array
    n_failed: jax.Array
    best_theta: jax.Array
    best_fitness: jax.Array
    sigma: jax.Array
    center: jax.Array
    theta: jax.Array
    fitness: jax.Array
    failed: jax.Array
    terms: dict


def strategy(cfg: CMAConfig, n: int, population: int):
    """(evosax strategy, its params with ``std_init = sigma_init``) for ``n`` free parameters."""
    cls = CMA_ES if cfg.strategy == "cma" else Sep_CMA_ES
    es = cls(population_size=int(population), solution=jnp.zeros((n,), jnp.float32))
    return es, es.default_params.replace(std_init=jnp.asarray(cfg.sigma_init, jnp.float32))


def _strong(tree):
    """Round-trip through numpy so every leaf is a strongly typed array (a restored checkpoint
    then has the same abstract signature as a fresh state: no retrace, identical numerics)."""
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), tree)


def init_state(spec: ParamSpec, cfg: CMAConfig, *, theta0=None, population: int | None = None,
               best: tuple | None = None) -> OptState:
    """Fresh CMA state with mean ``theta0 (n_free,)`` (default: the spec's free defaults),
    clipped into the ``init_margin`` box. ``best=(theta (n_free,), fitness ())`` carries a
    best-so-far over a restart."""
    lo, hi = spec.lower(), spec.upper()
    theta0 = spec.defaults(free_only=True) if theta0 is None else np.asarray(theta0, np.float32)
    m = cfg.init_margin
    theta0 = np.clip(theta0, lo + m * (hi - lo), hi - m * (hi - lo))
    es, params = strategy(cfg, spec.n_free, population or cfg.population)
    es_state = es.init(jax.random.PRNGKey(0), _box_maps(cfg.bounds, lo, hi)[1](theta0), params)  # key unused
    if best is None:
        best = (np.full(spec.n_free, np.nan, np.float32), np.float32(-np.inf))
    return _strong(OptState(es_state, jnp.asarray(best[0], jnp.float32), jnp.asarray(best[1], jnp.float32)))


def evaluate(fitness_fn: Callable, theta, chunk: int | None, per_candidate: bool):
    """``theta (pop, n_free)`` -> fitness ``(pop,)`` float32, failed ``(pop,)`` bool (given
    mask or non-finite fitness) and terms (dict of ``(pop,)`` float32, maybe empty);
    ``chunk`` candidates at a time (:func:`~mjxgait.core.batching.map_chunked`). ``theta``
    may be a tuple of arrays with the population axis first (the islands' ``(theta,
    island)``), handed to ``fitness_fn`` as one tuple."""
    pop = jax.tree.leaves(theta)[0].shape[0]
    out = map_chunked(fitness_fn, theta, chunk, batched=not per_candidate)
    out = tuple(out) if isinstance(out, (tuple, list)) else (out,)
    if not 1 <= len(out) <= 3:
        raise ValueError(f"fitness_fn must return fitness, (fitness, failed) or (fitness, failed, terms); "
                         f"got a tuple of {len(out)}")
    fit = jnp.asarray(out[0], jnp.float32).reshape(pop)
    failed = jnp.zeros((pop,), bool) if len(out) < 2 or out[1] is None else jnp.asarray(out[1], bool).reshape(pop)
    terms = {str(k): jnp.asarray(v, jnp.float32).reshape(pop) for k, v in (out[2] if len(out) == 3 else {}).items()}
    return fit, failed | ~jnp.isfinite(fit), terms


def ask(es, params, state: OptState, key):
    """The ask half of a generation: ``key`` splits into (ask, tell) keys; returns ``z (pop,
    n_free)`` (unbounded), the asked evosax state and the tell key. Pure; shared by
    :func:`make_generation` and the islands (:mod:`mjxgait.search.islands`), so one island's
    generation is exactly one separate run's."""
    k_ask, k_tell = jax.random.split(key)
    z, es_asked = es.ask(k_ask, state.es, params)
    return z, es_asked, k_tell


def tell(es, params, box, state: OptState, es_asked, z, theta, fit, failed, terms, k_tell):
    """The tell half: failed candidates get the generation's worst finite fitness, a
    generation with no success leaves the CMA state as it was, the best so far is updated.
    ``theta = box(z) (pop, n_free)``, ``fit``/``failed (pop,)``, ``terms`` {name: (pop,)}.
    Returns ``(OptState, GenStats)``."""
    ok = ~failed
    any_ok = jnp.any(ok)
    worst = jnp.min(jnp.where(ok, fit, jnp.inf))
    clean = jnp.where(ok, fit, jnp.where(any_ok, worst, 0.0))
    es_told, _ = es.tell(k_tell, z, -clean, es_asked, params)      # evosax minimises
    es_new = jax.tree.map(lambda new, old: jnp.where(any_ok, new, old), es_told, state.es)
    masked = jnp.where(ok, fit, -jnp.inf)
    i = jnp.argmax(masked)
    better = masked[i] > state.best_fitness
    best_theta = jnp.where(better, theta[i], state.best_theta)
    best_fit = jnp.where(better, masked[i], state.best_fitness)
    n_ok = jnp.sum(ok)
    mean = jnp.where(any_ok, jnp.sum(jnp.where(ok, fit, 0.0)) / jnp.maximum(n_ok, 1), jnp.nan)
    stats = GenStats(masked[i], mean, jnp.sum(failed).astype(jnp.int32), best_theta, best_fit,
                     es_new.std, box(es_new.mean), theta, fit, failed, terms)
    return OptState(es_new, best_theta, best_fit), stats


def make_generation(fitness_fn: Callable, spec: ParamSpec, cfg: CMAConfig, *,
                    population: int | None = None, per_candidate: bool = False,
                    mesh: Mesh | None = None):
    """Jitted, pure ``generation(opt_state, key) -> (opt_state, GenStats)``: ask -> fitness
    (chunked, optionally sharded) -> tell -> statistics.

    ``fitness_fn`` maps ``theta (pop, n_free)`` (or ``(n_free,)`` if ``per_candidate``) to
    fitness (higher = better), optionally with a failed mask and terms (module docstring).
    Population defaults to ``cfg.population``; the state must come from :func:`init_state`
    with the same. ``mesh``: a 1-D mesh with axis ``"pop"`` to shard the evaluation over
    (default: ``cfg.mesh()``; :mod:`mjxgait.search.sharding`). With a mesh, ``fitness_fn``
    sees ``pop / n_devices`` candidates per call and the state and stats are replicated over
    the mesh. The returned function has attributes ``population`` and ``mesh``.
    """
    pop = int(population or cfg.population)
    es, params = strategy(cfg, spec.n_free, pop)
    lo, hi = jnp.asarray(spec.lower()), jnp.asarray(spec.upper())
    box, _ = _box_maps(cfg.bounds, lo, hi)
    mesh = sharding.checked_mesh(cfg.mesh() if mesh is None else mesh, pop)

    evaluate_all = functools.partial(evaluate, fitness_fn, chunk=cfg.chunk, per_candidate=per_candidate)
    evaluate_pop = evaluate_all if mesh is None else sharding.block_evaluate(evaluate_all, mesh.size)

    def generation(state: OptState, key):
        z, asked, k_tell = ask(es, params, state, key)
        theta = box(z)
        fit, failed, terms = evaluate_pop(theta)
        return tell(es, params, box, state, asked, z, theta, fit, failed, terms, k_tell)

    fn = sharding.jit_generation(generation, mesh)
    fn.population = pop
    fn.mesh = mesh
    return fn


# -- restarts (host side, on the driver counters) ----------------------------------------------
def next_restart(counters: dict, gen_best: float, sigma: float, n_free: int, cfg: CMAConfig) -> tuple[dict, bool]:
    """The restart rule (module docstring) after one generation, as a pure function.

    ``counters``: the driver's ``restart``, ``population``, ``local_best`` (best fitness of
    the current restart) and ``stall`` (generations without improvement), plus any other keys
    (copied unchanged); ``gen_best``: this generation's best finite fitness; ``sigma``: the
    CMA step size after it. Returns (updated copy, whether CMA-ES restarts now); on a restart
    ``restart`` is incremented, ``population`` doubled for IPOP (capped at ``max_population``)
    and the stall counters reset."""
    c = dict(counters)
    if gen_best > c["local_best"] + cfg.tol_fun:
        c["local_best"], c["stall"] = gen_best, 0
    else:
        c["stall"] += 1
    collapsed = sigma < cfg.tol_sigma
    stalled = c["stall"] >= cfg.stall_horizon(n_free, c["population"])
    if not (collapsed or stalled) or c["restart"] >= cfg.restarts:
        return c, False
    c["restart"] += 1
    if cfg.restart_mode == "ipop":
        c["population"] = min(2 * c["population"], cfg.max_population or 2 ** 30)
    c["local_best"], c["stall"] = -math.inf, 0
    return c, True


def restart_mean(spec: ParamSpec, cfg: CMAConfig, restart: int, best_theta, best_fitness: float,
                 base_mean) -> np.ndarray:
    """The mean ``(n_free,)`` restart number ``restart`` (1-based) starts from:
    ``restart_from="best"`` -> ``best_theta`` (if ``best_fitness`` is finite), ``"random"`` ->
    uniform in the box (a key derived from ``cfg.seed`` and ``restart``, so reproducible),
    else ``base_mean`` (the run's initial mean)."""
    if cfg.restart_from == "best" and np.isfinite(float(best_fitness)):
        return np.asarray(best_theta)
    if cfg.restart_from == "random":
        u = jax.random.uniform(jax.random.fold_in(jax.random.PRNGKey(cfg.seed), 1_000_003 + restart),
                               (spec.n_free,))
        return np.asarray(spec.lower() + (spec.upper() - spec.lower()) * np.asarray(u))
    return base_mean


def maybe_restart(state: OptState, stats: GenStats, counters: dict, spec: ParamSpec, cfg: CMAConfig,
                  base_mean) -> tuple[OptState, dict]:
    """:func:`next_restart` and, on a restart, a fresh :func:`init_state` at
    :func:`restart_mean` carrying the best-so-far; ``stats`` on the host. Returns (state, counters)."""
    counters, restarted = next_restart(counters, float(stats.best), float(stats.sigma), spec.n_free, cfg)
    if restarted:
        mean = restart_mean(spec, cfg, counters["restart"], stats.best_theta, stats.best_fitness, base_mean)
        state = init_state(spec, cfg, theta0=mean, population=counters["population"],
                           best=(state.best_theta, state.best_fitness))
    return state, counters
