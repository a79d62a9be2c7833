"""The files of a CMA-ES run folder: ``history.csv`` rows, ``checkpoint.npz`` and ``population.npz``.

- ``history.csv``: header :data:`HISTORY_COLUMNS`, one row per generation
  (:func:`format_history_row`): ``generation`` (1-based), ``best`` / ``mean`` (this
  generation's best and mean finite fitness), ``n_failed``, ``sigma`` (CMA step size, z
  units), ``wall_s`` (cumulative optimiser wall time [s], including time before a resume),
  ``best_so_far``, ``restart``, ``population``, ``sim_s`` (simulated seconds of the
  generation, NaN if the fitness reports no ``sim_s`` term).
- ``checkpoint.npz`` (:func:`save_checkpoint`): ``leaf_<i>`` (the :class:`OptState` leaves in
  ``jax.tree.leaves`` order), ``key`` (PRNG key), ``history`` (float64 ``(generations,
  len(HISTORY_COLUMNS))``), ``meta`` (JSON string of the driver counters) and ``last.*`` (the
  last evaluated generation, :func:`population_arrays` without names).
- ``population.npz`` (:func:`save_population`): :func:`population_arrays` with names.

Every file is written to a temporary name and renamed, so a killed run never leaves a
truncated one.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.search.cmaes import OptState

HISTORY_COLUMNS = ("generation", "best", "mean", "n_failed", "sigma", "wall_s",
                   "best_so_far", "restart", "population", "sim_s")


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not belong to this run."""


def format_history_row(r) -> list:
    """One history row (``len(HISTORY_COLUMNS)`` numbers) as the strings of history.csv:
    integers for counts, ``repr`` floats (round-trip exact) for fitness and sigma, wall time
    to 1 ms, ``sim_s`` to 6 significant digits."""
    return [int(r[0]), *(repr(float(x)) for x in r[1:3]), int(r[3]), repr(float(r[4])),
            f"{float(r[5]):.3f}", repr(float(r[6])), int(r[7]), int(r[8]), f"{float(r[9]):.6g}"]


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


def _savez_atomic(path, arrays: dict) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return path


def save_population(path, last: dict, names) -> Path:
    """Write :func:`population_arrays` to ``path`` (npz) atomically."""
    return _savez_atomic(path, population_arrays(last, names))


def population_from_arrays(f, prefix: str = "") -> dict | None:
    """Inverse of :func:`population_arrays` on an open npz (keys under ``prefix``, e.g.
    ``"last."`` in a checkpoint): the ``last_population`` dict, or None if absent."""
    if prefix + "theta" not in f:
        return None
    g = lambda k: np.asarray(f[prefix + k])  # noqa: E731
    terms = {k[len(prefix) + 5:]: g(k[len(prefix):]) for k in f if k.startswith(prefix + "term.")}
    return dict(generation=int(g("generation")), restart=int(g("restart")), theta=g("theta"),
                fitness=g("fitness"), failed=g("failed"), terms=terms)


def save_checkpoint(path, state: OptState, key, meta: dict, history, population: dict | None = None) -> Path:
    """Write state leaves, PRNG key, driver counters (``meta``), history (rows of
    :data:`HISTORY_COLUMNS`) and the last evaluated generation (``population``, see
    :func:`population_arrays`; stored as ``last.*``) atomically (npz)."""
    leaves = jax.tree.leaves(state)
    arrays = {f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays.update(key=np.asarray(key), history=np.asarray(history, np.float64).reshape(-1, len(HISTORY_COLUMNS)),
                  meta=np.array(json.dumps(meta)))
    if population is not None:
        arrays.update({f"last.{k}": v for k, v in population_arrays(population).items()})
    return _savez_atomic(path, arrays)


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
    """Read a checkpoint written by :func:`save_checkpoint` into the structure of ``template``:
    ``(state, key, meta, history (generations, len(HISTORY_COLUMNS)) float64, last)``, ``last``
    the stored last generation (dict as ``CMAResult.last_population``) or None."""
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
        return state, jnp.asarray(f["key"]), meta, np.array(f["history"]), population_from_arrays(f, "last.")
