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

Several processes (:mod:`mjxgait.search.distributed`): after ``jax.distributed.initialize``
the mesh spans the devices of every process (:func:`resolve_devices`); every process runs the
same replicated ask/tell and its devices' blocks of the population, the inputs of the
generation program are made global arrays (:func:`to_global`) and its outputs are fully
replicated, so every process sees the same state and stats
(``tests/test_multiprocess.py``). Only process 0 writes files.
"""
from __future__ import annotations

from typing import Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjxgait.core.batching import check_divisible

POP_AXIS = "pop"


def resolve_devices(devices: int | None) -> list:
    """The devices a population is sharded over: ``None``/1 -> the first local one (no
    sharding), 0 -> all local devices, N -> the first N. In a run of several processes the
    population is always split over the devices of every process (``None``, 0, 1 -- the
    config's default -- or their number; another count raises). Raises ValueError if more
    devices are asked for than exist."""
    if jax.process_count() > 1:
        every = jax.devices()
        if devices not in (None, 0, 1, len(every)):
            raise ValueError(f"a run of {jax.process_count()} processes shards over all their {len(every)} "
                             f"devices; set optimizer.devices = 0 (or {len(every)}), not {devices}")
        return every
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
    """Inside ``shard_map``: ``evaluate(*xs)`` on this device's block of every ``xs`` (arrays
    with the population axis first, replicated: ``theta (pop, n_free)``, optionally per-candidate
    data such as the island index ``(pop,)``), ``pop / n_devices`` candidates, the result (a
    pytree of ``(block, ...)`` arrays) all-gathered, so every device holds the whole result
    in population order."""
    def sharded(*xs):
        block = xs[0].shape[0] // n_devices
        start = jax.lax.axis_index(POP_AXIS) * block
        local = [jax.lax.dynamic_slice_in_dim(x, start, block, axis=0) for x in xs]
        return jax.tree.map(lambda a: jax.lax.all_gather(a, POP_AXIS, tiled=True), evaluate(*local))
    return sharded


def spans_processes(mesh: Mesh | None) -> bool:
    """Whether ``mesh`` holds devices of other processes (a run of several)."""
    return mesh is not None and any(d.process_index != jax.process_index() for d in mesh.devices.flat)


def to_global(tree, mesh: Mesh | None):
    """``tree``'s arrays as arrays replicated over ``mesh`` when it spans several processes
    (each process passes its identical copy; arrays already global stay); else ``tree``."""
    if not spans_processes(mesh):
        return tree
    from jax.experimental import multihost_utils

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return x
        return multihost_utils.host_local_array_to_global_array(np.asarray(x), mesh, PartitionSpec())
    return jax.tree.map(one, tree)


def to_local(tree):
    """Replicated global arrays as this process's copy (a local array on its first device)."""
    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return x.addressable_data(0)
        return x
    return jax.tree.map(one, tree)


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
    fn = jax.jit(body, in_shardings=rep, out_shardings=rep)
    if not spans_processes(mesh):
        return fn
    joined = compile_then_meet(fn)
    return lambda state, key: joined(*to_global((state, key), mesh))


def compile_then_meet(fn: Callable) -> Callable:
    """``fn`` (a jitted program over devices of several processes) compiled ahead of time for
    each new input signature, then a :func:`~mjxgait.search.distributed.barrier`, so that
    every process starts its first run together (module docstring of
    :mod:`mjxgait.search.distributed`); later calls of that signature run the compiled
    program directly."""
    from mjxgait.search.distributed import barrier
    compiled = {}

    def run(*args):
        leaves, tree = jax.tree.flatten(args)
        key = (tree, tuple((np.shape(x), str(getattr(x, "dtype", type(x)))) for x in leaves))
        if key not in compiled:
            compiled[key] = fn.lower(*args).compile()
            barrier("compiled")
        return compiled[key](*args)
    return run


def jit_sharded(evaluate: Callable, mesh: Mesh | None, n_args: int = 1) -> Callable:
    """``jax.jit`` of ``evaluate(*xs)`` (arrays with the population axis first); with a mesh,
    split over its devices (:func:`block_evaluate`), the result replicated on every device
    and, across processes, handed back as this process's local copy (:func:`to_local`)."""
    if mesh is None:
        return jax.jit(evaluate)
    rep = NamedSharding(mesh, PartitionSpec())
    body = jax.shard_map(block_evaluate(evaluate, mesh.size), mesh=mesh, in_specs=(PartitionSpec(),) * n_args,
                         out_specs=PartitionSpec(), check_vma=False)
    fn = jax.jit(body, in_shardings=(rep,) * n_args, out_shardings=rep)
    if not spans_processes(mesh):
        return fn
    joined = compile_then_meet(fn)
    return lambda *xs: to_local(joined(*to_global(xs, mesh)))
