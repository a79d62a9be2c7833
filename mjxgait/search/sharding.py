"""Sharding a CMA-ES generation's population over devices (``CMAConfig.devices``).

With more than one device the fitness of a generation is evaluated with ``jax.shard_map``
over a 1-D mesh (axis ``"pop"``): the population axis is split into equal contiguous blocks,
one per device, while ask, tell, the failure handling and the best-so-far bookkeeping run
replicated on every device (they are cheap next to a rollout); the whole generation is one
``shard_map`` program whose only collective is the all-gather of the fitness blocks. With a
fitness that is computed the same at any batch size (the toy objectives) a run is
bit-identical on 1, 4 or all devices for the same seed (``tests/test_distributed.py``). An
MJX rollout is not: XLA optimises the sharded module slightly differently, float32 rounding
differs in the last bits and contact dynamics amplify it, as changing the batch size or
``chunk`` on one device does (measurements: docs/design-notes.md, ``search.sharding``). The population (and ``max_population``) must be a
multiple of the device count. On a CPU host, virtual devices come from
``XLA_FLAGS=--xla_force_host_platform_device_count=N`` set before jax is imported.

Several hosts (not exercised by the tests): start one process per host, call
:func:`mjxgait.search.distributed.init_distributed_from_env` (``jax.distributed.initialize``)
before anything else touches jax, and pass ``mesh=jax.sharding.Mesh(np.array(jax.devices()),
("pop",))`` -- the same mesh over the *global* device list -- to
:func:`mjxgait.search.cmaes.make_generation` / :func:`mjxgait.search.driver.run_cmaes` in
every process, with the same config and seed. Every process then runs the same replicated
ask/tell and its own slice of the population; the generation's outputs are fully
replicated, so every process sees the same state and stats. Only process 0
(``jax.process_index() == 0``) should write files; the others pass ``out_dir=None``.
"""
from __future__ import annotations

from typing import Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjxgait.core.batching import check_divisible

POP_AXIS = "pop"


def resolve_devices(devices: int | None) -> list:
    """The local devices a population is sharded over: ``None``/1 -> the first one (no
    sharding), 0 -> all local devices, N -> the first N. Raises ValueError if more devices
    are asked for than exist."""
    local = jax.local_devices()
    n = 1 if devices is None else (len(local) if devices == 0 else int(devices))
    if n > len(local):
        raise ValueError(f"CMAConfig.devices={n} but only {len(local)} local "
                         f"{local[0].platform} device(s) exist (on CPU set XLA_FLAGS="
                         f"--xla_force_host_platform_device_count={n} before starting)")
    return local[:n]


def population_mesh(devices: list) -> Mesh | None:
    """1-D mesh (axis ``"pop"``) over ``devices``, or None for a single device."""
    return Mesh(np.array(devices), (POP_AXIS,)) if len(devices) > 1 else None


def checked_mesh(mesh: Mesh | None, population: int) -> Mesh | None:
    """``mesh`` if it shards ``population`` candidates over more than one device (1-D, axis
    ``"pop"``, population a multiple of its size; ValueError otherwise), else None."""
    if mesh is None:
        return None
    if mesh.axis_names != (POP_AXIS,):
        raise ValueError(f"make_generation: mesh must be 1-D with axis {POP_AXIS!r}, got {mesh.axis_names}")
    if mesh.size <= 1:
        return None
    check_divisible(population, mesh.size)
    return mesh


def block_evaluate(evaluate: Callable, n_devices: int) -> Callable:
    """Inside ``shard_map``: ``theta (pop, n_free)`` (replicated) -> this device's block of
    ``pop / n_devices`` candidates evaluated by ``evaluate`` (a pytree of ``(block, ...)``
    arrays), then all-gathered, so every device holds the whole result in population order."""
    def sharded(theta):
        block = theta.shape[0] // n_devices
        start = jax.lax.axis_index(POP_AXIS) * block
        local = jax.lax.dynamic_slice_in_dim(theta, start, block, axis=0)
        return jax.tree.map(lambda a: jax.lax.all_gather(a, POP_AXIS, tiled=True), evaluate(local))
    return sharded


def jit_generation(generation: Callable, mesh: Mesh | None) -> Callable:
    """``jax.jit`` of ``generation(state, key) -> (state, stats)``; with a mesh, as one
    per-device ``shard_map`` program: ask, tell and the bookkeeping run replicated (identical
    inputs -> identical outputs on every device, no partitioner choices that could reorder the
    tell's reductions); only the fitness is split (:func:`block_evaluate`)."""
    if mesh is None:
        return jax.jit(generation)
    rep = NamedSharding(mesh, PartitionSpec())
    body = jax.shard_map(generation, mesh=mesh, in_specs=(PartitionSpec(), PartitionSpec()),
                         out_specs=PartitionSpec(), check_vma=False)
    return jax.jit(body, in_shardings=rep, out_shardings=rep)
