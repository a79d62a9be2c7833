"""Optimiser core: bounded CMA-ES (evosax) with restarts and checkpoints, then gradient refinement (optax).

Conventions
- ``theta``: free parameter vector ``(n_free,)`` inside the box ``[lower, upper]`` of a
  :class:`~mjxgait.core.params.ParamSpec`. The optimisers work on an unbounded ``z`` with
  ``theta = lower + (upper - lower) * b(z)``, so every candidate respects the bounds by
  construction. CMA-ES uses ``bounds="reflect"`` (default): ``b`` is the triangle wave
  (:func:`reflect_unit`), z is the normalised box position, mirrored at the bounds, and
  ``sigma_init`` is a fraction of each range. ``bounds="sigmoid"`` (:func:`to_bounded`)
  is smooth but flat far from the centre: on a GPU ``muscle8_walk`` sweep (population
  2048) its step size grew from 0.38 to 99 in 30 generations while the best stalled, the
  mean drifting along the saturated plateau; reflection has no plateau. Gradient
  refinement (:func:`refine`) keeps the smooth sigmoid map.
- Fitness: **higher is better** (thesis objectives are converted by the caller).
  evosax minimises, so it is told ``-fitness``. ``fitness_fn(theta (pop, n_free)) -> (pop,)``
  or ``-> (fitness (pop,), failed (pop,) bool)`` or ``-> (fitness, failed, terms)`` with
  ``terms`` a dict of per-candidate ``(pop,)`` arrays (objective terms, recorded in
  :attr:`GenStats.terms` and the last generation's population). NaN/inf or ``failed`` marks a failed
  candidate: it gets the worst *finite* fitness of its generation (ranked last by CMA-ES) and
  can never become the best. A generation in which every candidate fails leaves the CMA
  state untouched (only the PRNG key advances).
- Restarts (:class:`CMAConfig`): after a generation, if ``sigma < tol_sigma`` (collapse) or the
  best of the current restart has not improved by more than ``tol_fun`` for
  ``stall_generations`` generations, CMA-ES restarts (at most ``restarts`` times) from
  ``restart_from`` with a fresh ``sigma_init``; ``restart_mode="ipop"`` doubles the
  population (Auger & Hansen 2005; one new compile per population size), ``"same"`` keeps it.
  The best-so-far is carried across restarts.
- Devices (:class:`CMAConfig` ``devices``): with more than one device the fitness of a
  generation is evaluated with ``jax.shard_map`` over a 1-D mesh (axis ``"pop"``): the
  population axis is split into equal contiguous blocks, one per device, while ask, tell, the
  failure handling and the best-so-far bookkeeping run replicated on every device (they are
  cheap next to a rollout); the whole generation is one ``shard_map`` program whose only
  collective is the all-gather of the fitness blocks. With a fitness that is computed the same
  at any batch size (the toy objectives) a run is bit-identical on 1, 4 or all devices for the
  same seed (``tests/test_distributed.py``). An MJX rollout is not: XLA optimises the sharded
  module slightly differently, float32 rounding differs in the last bits and contact dynamics
  amplify it (measured on the embedded default, 0.1 s rollouts, 2 CPU devices: 2 of 4
  candidates differ, by 4e-7 and by 0.028 in fitness) -- the same kind of difference as
  changing the batch size or ``chunk`` on one device (batch 1 vs 4 moved the same candidate by
  0.028). The population (and ``max_population``) must be a multiple of the device count. On a CPU host, virtual devices come from
  ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` set before jax is imported.

  Several hosts (not exercised by the tests): start one process per host, call
  :func:`mjxgait.search.distributed.init_distributed_from_env` (``jax.distributed.initialize``)
  before anything else touches jax, and pass ``mesh=jax.sharding.Mesh(np.array(jax.devices()),
  ("pop",))`` -- the same mesh over the *global* device list -- to :func:`make_generation` /
  :func:`run_cmaes` in every process, with the same config and seed. Every process then runs
  the same replicated ask/tell and its own slice of the population; the generation's outputs
  are fully replicated, so every process sees the same state and stats. Only process 0
  (``jax.process_index() == 0``) should write ``out_dir``; the others pass ``out_dir=None``.
"""
from __future__ import annotations

import csv
import functools
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from evosax.algorithms import CMA_ES, Sep_CMA_ES
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjxgait.core.params import ParamSpec
from mjxgait.search.bounds import _box_maps, reflect_unit, to_bounded, to_unbounded  # noqa: F401  (re-exported)

HISTORY_COLUMNS = ("generation", "best", "mean", "n_failed", "sigma", "wall_s",
                   "best_so_far", "restart", "population", "sim_s")


# -- configuration and state ----------------------------------------------------------------
@dataclass(frozen=True)
class CMAConfig:
    """CMA-ES settings (hashable). ``stall_generations=None`` -> ``10 + ceil(30 n / population)``
    (Hansen's TolHistFun horizon). ``init_margin``: the initial mean's normalised position is
    clipped into ``[m, 1 - m]`` so a default on a bound still lets the search move.
    ``chunk``: evaluate the population in blocks of this many candidates with ``lax.map``
    (bounded memory); None = all at once. evosax's recombination weights are the fixed log
    weights over the best half, so no elite-ratio knob is exposed.
    ``devices``: evaluate the population sharded over this many local devices (module
    docstring); None or 1 = one device, no sharding (the default); 0 = all local devices.
    Not part of :meth:`fingerprint`, so a resumed run may use another device count."""

    population: int = 32
    generations: int = 100
    sigma_init: float = 0.2          # fraction of each range ("reflect"), z units ("sigmoid")
    bounds: str = "reflect"          # "reflect" | "sigmoid" (see module docstring)
    strategy: str = "cma"            # "cma" | "sep_cma"
    restarts: int = 0                # maximum number of restarts
    restart_mode: str = "ipop"       # "ipop" (double population) | "same"
    restart_from: str = "init"       # "init" (initial mean) | "best" | "random" (uniform in box)
    max_population: int | None = None
    seed: int = 0
    tol_sigma: float = 1e-6
    tol_fun: float = 1e-9
    stall_generations: int | None = None
    init_margin: float = 0.02
    chunk: int | None = None
    target: float | None = None      # stop once best_so_far >= target
    max_wall_s: float | None = None  # stop (normally, with outputs) once the run's wall time passes this
    devices: int | None = None       # None/1 = one device; 0 = all local devices; N = N local devices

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
            if self.devices > 1:
                _check_divisible(self.population, self.devices, "population")
                if self.max_population is not None:
                    _check_divisible(self.max_population, self.devices, "max_population")

    def resolve_devices(self) -> list:
        """The local devices the population is sharded over (one entry = no sharding).
        Raises ValueError if more devices are asked for than exist."""
        local = jax.local_devices()
        n = 1 if self.devices is None else (len(local) if self.devices == 0 else int(self.devices))
        if n > len(local):
            raise ValueError(f"CMAConfig.devices={n} but only {len(local)} local "
                             f"{local[0].platform} device(s) exist (on CPU set XLA_FLAGS="
                             f"--xla_force_host_platform_device_count={n} before starting)")
        return local[:n]

    def mesh(self) -> Mesh | None:
        """1-D mesh (axis ``"pop"``) over :meth:`resolve_devices`, or None for one device."""
        devs = self.resolve_devices()
        return Mesh(np.array(devs), (POP_AXIS,)) if len(devs) > 1 else None

    def stall_horizon(self, n_free: int, population: int) -> int:
        if self.stall_generations is not None:
            return int(self.stall_generations)
        return 10 + math.ceil(30 * n_free / population)

    def fingerprint(self) -> dict:
        """Fields that must match for a resume (run length, target and chunking may change)."""
        return {k: v for k, v in asdict(self).items() if k not in ("generations", "target", "chunk", "devices",
                                                                 "max_wall_s")}


POP_AXIS = "pop"


def _check_divisible(population: int, n_devices: int, what: str = "population") -> None:
    if population % n_devices:
        raise ValueError(f"{what} {population} is not divisible by the {n_devices} devices it is "
                         f"sharded over; choose a multiple of {n_devices} (or fewer devices)")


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


def _strategy(cfg: CMAConfig, n: int, population: int):
    cls = CMA_ES if cfg.strategy == "cma" else Sep_CMA_ES
    es = cls(population_size=int(population), solution=jnp.zeros((n,), jnp.float32))
    return es, es.default_params.replace(std_init=jnp.asarray(cfg.sigma_init, jnp.float32))


def _strong(tree):
    """Round-trip through numpy so every leaf is a strongly typed array (a restored checkpoint
    then has the same abstract signature as a fresh state: no retrace, identical numerics)."""
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), tree)


def init_state(spec: ParamSpec, cfg: CMAConfig, *, theta0=None, population: int | None = None,
               best: tuple | None = None) -> OptState:
    """Fresh CMA state with mean ``theta0`` (default: the spec's free defaults), clipped into
    the ``init_margin`` box. ``best=(theta, fitness)`` carries a best-so-far over a restart."""
    lo, hi = spec.lower(), spec.upper()
    theta0 = spec.defaults(free_only=True) if theta0 is None else np.asarray(theta0, np.float32)
    m = cfg.init_margin
    theta0 = np.clip(theta0, lo + m * (hi - lo), hi - m * (hi - lo))
    es, params = _strategy(cfg, spec.n_free, population or cfg.population)
    es_state = es.init(jax.random.PRNGKey(0), _box_maps(cfg.bounds, lo, hi)[1](theta0), params)  # key unused
    if best is None:
        best = (np.full(spec.n_free, np.nan, np.float32), np.float32(-np.inf))
    return _strong(OptState(es_state, jnp.asarray(best[0], jnp.float32), jnp.asarray(best[1], jnp.float32)))


def _evaluate(fitness_fn, theta, chunk, per_candidate):
    """fitness (pop,) float32, failed (pop,) bool and terms (dict of (pop,) float32, maybe
    empty), optionally chunked with lax.map."""
    pop = theta.shape[0]
    if per_candidate:
        out = jax.lax.map(fitness_fn, theta, batch_size=chunk) if chunk else jax.vmap(fitness_fn)(theta)
    elif chunk and chunk < pop:
        n_blocks = -(-pop // chunk)
        pad = n_blocks * chunk - pop
        padded = jnp.concatenate([theta, jnp.repeat(theta[-1:], pad, axis=0)]) if pad else theta
        out = jax.lax.map(fitness_fn, padded.reshape(n_blocks, chunk, -1))
        out = jax.tree.map(lambda a: a.reshape((n_blocks * chunk,) + a.shape[2:])[:pop], out)
    else:
        out = fitness_fn(theta)
    out = tuple(out) if isinstance(out, (tuple, list)) else (out,)
    if not 1 <= len(out) <= 3:
        raise ValueError(f"fitness_fn must return fitness, (fitness, failed) or (fitness, failed, terms); "
                         f"got a tuple of {len(out)}")
    fit = jnp.asarray(out[0], jnp.float32).reshape(pop)
    failed = jnp.zeros((pop,), bool) if len(out) < 2 or out[1] is None else jnp.asarray(out[1], bool).reshape(pop)
    terms = {str(k): jnp.asarray(v, jnp.float32).reshape(pop) for k, v in (out[2] if len(out) == 3 else {}).items()}
    return fit, failed | ~jnp.isfinite(fit), terms


def _local_block_evaluate(fitness_fn, chunk, per_candidate, n_devices: int):
    """Inside ``shard_map``: ``theta (pop, n)`` (replicated) -> this device's block of
    ``pop / n_devices`` candidates evaluated, then all-gathered, so every device holds the
    whole ``(fit, failed, terms)`` in population order."""
    def evaluate(theta):
        block = theta.shape[0] // n_devices
        start = jax.lax.axis_index(POP_AXIS) * block
        local = jax.lax.dynamic_slice_in_dim(theta, start, block, axis=0)
        return jax.tree.map(lambda a: jax.lax.all_gather(a, POP_AXIS, tiled=True),
                            _evaluate(fitness_fn, local, chunk, per_candidate))
    return evaluate


def make_generation(fitness_fn: Callable, spec: ParamSpec, cfg: CMAConfig, *,
                    population: int | None = None, per_candidate: bool = False,
                    mesh: Mesh | None = None):
    """Jitted ``generation(opt_state, key) -> (opt_state, GenStats)``: ask -> fitness -> tell.

    ``fitness_fn`` maps ``theta (pop, n_free)`` (or ``(n_free,)`` if ``per_candidate``) to
    fitness (higher = better), optionally with a failed mask (module docstring). Population
    defaults to ``cfg.population``; the state must come from :func:`init_state` with the same.
    ``mesh``: a 1-D mesh with axis ``"pop"`` to shard the evaluation over (default:
    ``cfg.mesh()``, i.e. ``cfg.devices`` local devices; a mesh over ``jax.devices()`` for
    several hosts, module docstring). With a mesh, ``fitness_fn`` sees ``pop / n_devices``
    candidates per call and the state and stats are replicated over the mesh.
    """
    pop = int(population or cfg.population)
    es, params = _strategy(cfg, spec.n_free, pop)
    lo, hi = jnp.asarray(spec.lower()), jnp.asarray(spec.upper())
    box, _ = _box_maps(cfg.bounds, lo, hi)
    mesh = cfg.mesh() if mesh is None else mesh
    if mesh is not None and mesh.axis_names != (POP_AXIS,):
        raise ValueError(f"make_generation: mesh must be 1-D with axis {POP_AXIS!r}, got {mesh.axis_names}")
    if mesh is not None and mesh.size > 1:
        _check_divisible(pop, mesh.size)
        evaluate = _local_block_evaluate(fitness_fn, cfg.chunk, per_candidate, mesh.size)
    else:
        mesh = None
        evaluate = functools.partial(_evaluate, fitness_fn, chunk=cfg.chunk, per_candidate=per_candidate)

    def generation(state: OptState, key):
        k_ask, k_tell = jax.random.split(key)
        z, es_asked = es.ask(k_ask, state.es, params)
        theta = box(z)
        fit, failed, terms = evaluate(theta)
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

    if mesh is None:
        fn = jax.jit(generation)
    else:
        # The whole generation is one per-device program: ask, tell and the bookkeeping run
        # replicated (identical inputs -> identical outputs on every device, no partitioner
        # choices that could reorder the tell's reductions); only the fitness is split.
        rep = NamedSharding(mesh, PartitionSpec())
        body = jax.shard_map(generation, mesh=mesh, in_specs=(PartitionSpec(), PartitionSpec()),
                             out_specs=PartitionSpec(), check_vma=False)
        fn = jax.jit(body, in_shardings=rep, out_shardings=rep)
    fn.population = pop
    fn.mesh = mesh
    return fn


# -- checkpoints ------------------------------------------------------------------------------
def population_arrays(last: dict, names=None) -> dict[str, np.ndarray]:
    """The last evaluated generation (``CMAResult.last_population``) as flat arrays, the
    layout of ``population.npz``: ``theta (pop, n_free)`` float32, ``fitness (pop,)`` float32
    (NaN/inf where failed), ``failed (pop,)`` bool, ``generation`` and ``restart`` (ints: the
    generation number, 1-based, and the restart it belongs to), ``term.<name> (pop,)`` per
    objective term, and ``names (n_free,)`` (the free parameter names) if given."""
    a = {"theta": np.asarray(last["theta"], np.float32), "fitness": np.asarray(last["fitness"], np.float32),
         "failed": np.asarray(last["failed"], bool), "generation": np.asarray(int(last["generation"])),
         "restart": np.asarray(int(last["restart"]))}
    a.update({f"term.{k}": np.asarray(v, np.float32) for k, v in last["terms"].items()})
    if names is not None:
        a["names"] = np.array([str(n) for n in names])
    return a


def save_population(path, last: dict, names) -> Path:
    """Write :func:`population_arrays` to ``path`` (npz) atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **population_arrays(last, names))
    os.replace(tmp, path)
    return path


def _population_from_arrays(f, prefix: str = "") -> dict | None:
    if prefix + "theta" not in f:
        return None
    g = lambda k: np.asarray(f[prefix + k])  # noqa: E731
    terms = {k[len(prefix) + 5:]: g(k[len(prefix):]) for k in f if k.startswith(prefix + "term.")}
    return dict(generation=int(g("generation")), restart=int(g("restart")), theta=g("theta"),
                fitness=g("fitness"), failed=g("failed"), terms=terms)


def save_checkpoint(path, state: OptState, key, meta: dict, history: np.ndarray,
                    population: dict | None = None) -> Path:
    """Write state leaves, PRNG key, driver counters (``meta``), history and the last
    evaluated generation (``population``, see :func:`population_arrays`; stored as
    ``last.*``) atomically (npz)."""
    path = Path(path)
    leaves = jax.tree.leaves(state)
    arrays = {f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays.update(key=np.asarray(key), history=np.asarray(history, np.float64).reshape(-1, len(HISTORY_COLUMNS)),
                  meta=np.array(json.dumps(meta)))
    if population is not None:
        arrays.update({f"last.{k}": v for k, v in population_arrays(population).items()})
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return path


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not belong to this run."""


def read_checkpoint_meta(path) -> dict:
    """The driver counters of a checkpoint (cheap; no compile): raises
    :class:`CheckpointError` for a missing, truncated or corrupt file."""
    try:
        with np.load(path) as f:
            meta = json.loads(str(f["meta"]))
            missing = {"key", "history", "leaf_0"} - set(f.files)
        if missing or not isinstance(meta, dict) or "generation" not in meta:
            raise ValueError(f"missing entries {sorted(missing) or ['meta.generation']}")
        return meta
    except Exception as e:       # BadZipFile, EOFError, OSError, KeyError, JSON errors ...
        if isinstance(e, CheckpointError):
            raise
        raise CheckpointError(f"checkpoint {path} is unreadable or corrupt ({type(e).__name__}: {e}); "
                              f"start a new run with another --out") from None


def load_checkpoint(path, template: OptState):
    """Read a checkpoint written by :func:`save_checkpoint` into the structure of ``template``."""
    read_checkpoint_meta(path)
    with np.load(path) as f:
        meta = json.loads(str(f["meta"]))
        tmpl, treedef = jax.tree.flatten(template)
        leaves = [f[f"leaf_{i}"] for i in range(len(tmpl))]
        for a, b in zip(leaves, tmpl):
            if a.shape != b.shape or a.dtype != b.dtype:
                raise CheckpointError(f"checkpoint {path} does not match the optimiser state "
                                 f"({a.shape} {a.dtype} vs {b.shape} {b.dtype})")
        state = jax.tree.unflatten(treedef, [jnp.asarray(x) for x in leaves])
        return state, jnp.asarray(f["key"]), meta, np.array(f["history"])


# -- driver -------------------------------------------------------------------------------------
class CMAResult(NamedTuple):
    """``best_theta (n_free,)`` bounded; ``best_params`` named (all params); ``history``
    ``(generations, len(HISTORY_COLUMNS))`` rows as in history.csv; ``state`` final OptState;
    ``last_population``: the last evaluated generation, dict with ``generation``, ``restart``,
    ``theta (pop, n_free)``, ``fitness (pop,)``, ``failed (pop,)``, ``terms`` (dict of
    ``(pop,)``), None if no generation was ever evaluated (see :func:`population_arrays`)."""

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


def run_cmaes(fitness_fn: Callable, spec: ParamSpec, cfg: CMAConfig, *, out_dir=None,
              checkpoint_every: int = 10, resume: bool | str = False, callback=None,
              progress: bool = True, theta0=None, per_candidate: bool = False,
              mesh: Mesh | None = None) -> CMAResult:
    """Run CMA-ES for ``cfg.generations`` generations (one jitted call each).

    With ``out_dir``: ``history.csv`` (HISTORY_COLUMNS; ``wall_s`` cumulative, including time
    before a resume), ``checkpoint.npz`` every ``checkpoint_every`` generations and at the end,
    ``best_params.json`` and ``population.npz`` (the last evaluated generation,
    :func:`population_arrays`). ``resume=True`` continues from ``out_dir/checkpoint.npz``
    bit-identically to an uninterrupted run (``"auto"``: only if it exists). ``callback(gen,
    stats, state)`` after each generation (``gen`` = generations done); returning True stops.
    ``mesh``: see :func:`make_generation` (default ``cfg.mesh()`` from ``cfg.devices``); the
    result is the same for any device count.
    """
    n = spec.n_free
    out = Path(out_dir) if out_dir is not None else None
    ckpt = out / "checkpoint.npz" if out is not None else None
    gens = {}
    mesh = cfg.mesh() if mesh is None else mesh

    def gen_fn(pop):
        if pop not in gens:
            gens[pop] = make_generation(fitness_fn, spec, cfg, population=pop, per_candidate=per_candidate,
                                        mesh=mesh)
        return gens[pop]

    base_mean = spec.defaults(free_only=True) if theta0 is None else np.asarray(theta0, np.float32)
    meta = dict(generation=0, restart=0, population=cfg.population, local_best=-math.inf, stall=0,
                wall_s=0.0, evaluations=0, config=cfg.fingerprint(), n_free=n,
                free_names=list(spec.free_names), base_mean=[float(x) for x in base_mean])
    history = np.zeros((0, len(HISTORY_COLUMNS)))
    if resume and (out is None or (resume is True and not ckpt.is_file())):
        raise FileNotFoundError(f"resume requested but no checkpoint at {ckpt}")
    if resume and ckpt.is_file():
        saved = read_checkpoint_meta(ckpt)
        if saved.get("config") != cfg.fingerprint() or saved.get("free_names") != list(spec.free_names):
            raise CheckpointError(f"checkpoint {ckpt} was written with another config/spec: {saved.get('config')}")
        state, key, meta, history = load_checkpoint(ckpt, init_state(spec, cfg, population=saved["population"]))
        with np.load(ckpt) as f:
            last = _population_from_arrays(f, "last.")
        base_mean = np.asarray(meta["base_mean"], np.float32)      # restarts "from init" use the original mean
    else:
        state, key = init_state(spec, cfg, theta0=base_mean), jax.random.PRNGKey(cfg.seed)
        last = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "history.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(HISTORY_COLUMNS)
            w.writerows([_fmt_row(r) for r in history])
        if ckpt is not None and checkpoint_every and not (resume and ckpt.is_file()):
            # generation 0 (initial state and key) before the first compile: a run stopped
            # at any moment from here on can be resumed (and then equals an uninterrupted one)
            save_checkpoint(ckpt, state, key, meta, history, None)

    from tqdm.auto import tqdm
    bar = tqdm(total=cfg.generations, initial=min(meta["generation"], cfg.generations),
               desc=f"{cfg.strategy}", disable=not progress, dynamic_ncols=True)
    t_start, wall0 = time.perf_counter(), meta["wall_s"]
    stop_reason = "generations"
    rows = list(history)
    from mjxgait.core.runinfo import Progress, expect_text, remember_seconds
    say = Progress(quiet=not progress)
    compiled = set()
    try:
        while meta["generation"] < cfg.generations:
            pop = meta["population"]
            key, sub = jax.random.split(key)
            first = pop not in compiled
            if first:
                ckey = f"the generation program ({cfg.strategy}, population {pop}, {n} free parameters)"
                bar.clear()
                say(f"compiling {ckey} ({expect_text(ckey)}); the first generation includes it ...")
                t_c = time.perf_counter()
            state, stats = gen_fn(pop)(state, sub)
            s = jax.device_get(stats)
            if first:
                compiled.add(pop)
                remember_seconds(ckey, time.perf_counter() - t_c)
                bar.clear()
                say(f"first generation (compile + run) took {time.perf_counter() - t_c:.3g} s")
            meta["generation"] += 1
            meta["evaluations"] += pop
            meta["wall_s"] = wall0 + time.perf_counter() - t_start
            row = [meta["generation"], float(s.best), float(s.mean), int(s.n_failed), float(s.sigma),
                   meta["wall_s"], float(s.best_fitness), meta["restart"], pop,
                   float(np.sum(s.terms["sim_s"])) if "sim_s" in s.terms else float("nan")]
            last = dict(generation=meta["generation"], restart=meta["restart"], theta=s.theta,
                        fitness=s.fitness, failed=s.failed, terms=dict(s.terms))
            rows.append(row)
            if out is not None:
                with open(out / "history.csv", "a", newline="") as fh:
                    csv.writer(fh).writerow(_fmt_row(row))
            bar.update(1)
            bar.set_postfix(best=f"{float(s.best_fitness):.4g}", gen_best=f"{float(s.best):.4g}",
                            mean=f"{float(s.mean):.4g}", sigma=f"{float(s.sigma):.3g}",
                            failed=int(s.n_failed), pop=pop)
            state = _maybe_restart(state, s, meta, spec, cfg, base_mean)
            done = meta["generation"] >= cfg.generations
            if ckpt is not None and checkpoint_every and (meta["generation"] % checkpoint_every == 0 or done):
                save_checkpoint(ckpt, state, key, meta, np.array(rows), last)
            if cfg.target is not None and float(s.best_fitness) >= cfg.target:
                stop_reason = "target"
            if cfg.max_wall_s and time.perf_counter() - t_start >= cfg.max_wall_s:
                stop_reason = "wall_time"
            if callback is not None and callback(meta["generation"], s, state):
                stop_reason = "callback"
            if stop_reason != "generations":
                break
    finally:
        bar.close()
    if ckpt is not None and checkpoint_every:
        save_checkpoint(ckpt, state, key, meta, np.array(rows), last)
    best_theta = np.asarray(state.best_theta)
    best_fit = float(state.best_fitness)
    best_params = spec.to_dict(best_theta) if np.all(np.isfinite(best_theta)) else {}
    if out is not None and best_params:
        spec.save(out / "best_params.json", best_theta, fitness=best_fit, generations=meta["generation"])
    if out is not None and last is not None:
        save_population(out / "population.npz", last, spec.free_names)
    return CMAResult(best_theta, best_fit, best_params, np.array(rows).reshape(-1, len(HISTORY_COLUMNS)),
                     meta["generation"], meta["restart"], meta["population"], meta["evaluations"],
                     meta["wall_s"], stop_reason, state, last)


def _fmt_row(r):
    return [int(r[0]), *(repr(float(x)) for x in r[1:3]), int(r[3]), repr(float(r[4])),
            f"{float(r[5]):.3f}", repr(float(r[6])), int(r[7]), int(r[8]), f"{float(r[9]):.6g}"]


def _maybe_restart(state, s, meta, spec, cfg, base_mean):
    """Host-side restart rule (module docstring); updates ``meta`` in place."""
    if float(s.best) > meta["local_best"] + cfg.tol_fun:
        meta["local_best"], meta["stall"] = float(s.best), 0
    else:
        meta["stall"] += 1
    collapsed = float(s.sigma) < cfg.tol_sigma
    stalled = meta["stall"] >= cfg.stall_horizon(spec.n_free, meta["population"])
    if not (collapsed or stalled) or meta["restart"] >= cfg.restarts:
        return state
    meta["restart"] += 1
    if cfg.restart_mode == "ipop":
        meta["population"] = min(2 * meta["population"], cfg.max_population or 2 ** 30)
    if cfg.restart_from == "best" and np.isfinite(float(s.best_fitness)):
        mean = np.asarray(s.best_theta)
    elif cfg.restart_from == "random":
        u = jax.random.uniform(jax.random.fold_in(jax.random.PRNGKey(cfg.seed), 1_000_003 + meta["restart"]),
                               (spec.n_free,))
        mean = np.asarray(spec.lower() + (spec.upper() - spec.lower()) * np.asarray(u))
    else:
        mean = base_mean
    meta["local_best"], meta["stall"] = -math.inf, 0
    return init_state(spec, cfg, theta0=mean, population=meta["population"],
                      best=(state.best_theta, state.best_fitness))

