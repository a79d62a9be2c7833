"""Several hosts: one JAX process per host, joined by ``jax.distributed.initialize``.

How a multi-host CMA-ES run is meant to be wired (not exercised by the tests, which use
virtual CPU devices of one process; see :mod:`mjxgait.search.sharding`):

1. Start the same command on every host with the environment below, e.g. for 2 hosts::

       JAX_COORDINATOR_ADDRESS=host0:12345 JAX_NUM_PROCESSES=2 JAX_PROCESS_ID=0  (host 0)
       JAX_COORDINATOR_ADDRESS=host0:12345 JAX_NUM_PROCESSES=2 JAX_PROCESS_ID=1  (host 1)

   (``JAX_LOCAL_DEVICE_IDS=0,1,...`` optionally limits the GPUs a process uses).
2. Call :func:`init_distributed_from_env` first, before any other jax call.
3. Build the mesh over the *global* device list, identically in every process::

       mesh = jax.sharding.Mesh(np.array(jax.devices()), ("pop",))
       run_cmaes(fitness, spec, cfg, mesh=mesh, out_dir=out if jax.process_index() == 0 else None)

   with the same config and seed everywhere. The population must be a multiple of
   ``len(jax.devices())``. Ask/tell run replicated on every device, each device evaluates its
   block of the population, the blocks are all-gathered, so every process holds the same
   (fully replicated) state and statistics; only process 0 writes files. Untested here (one
   host only): if ``jit`` refuses the process-local initial state/key for the global mesh,
   convert them first with ``jax.experimental.multihost_utils.host_local_array_to_global_array``
   (spec ``PartitionSpec()``), the same on every process.

Without the environment variables nothing happens and jax stays a single process (the
default for every command of the package).
"""
from __future__ import annotations

import os

ENV_COORDINATOR = "JAX_COORDINATOR_ADDRESS"
ENV_NUM_PROCESSES = "JAX_NUM_PROCESSES"
ENV_PROCESS_ID = "JAX_PROCESS_ID"
ENV_LOCAL_DEVICE_IDS = "JAX_LOCAL_DEVICE_IDS"


def distributed_env(environ=None) -> dict | None:
    """``{coordinator_address, num_processes, process_id[, local_device_ids]}`` from the
    environment, or None when ``JAX_COORDINATOR_ADDRESS`` / ``JAX_NUM_PROCESSES`` /
    ``JAX_PROCESS_ID`` are not all set. Raises ValueError on malformed values."""
    env = os.environ if environ is None else environ
    names = (ENV_COORDINATOR, ENV_NUM_PROCESSES, ENV_PROCESS_ID)
    present = [n for n in names if env.get(n, "").strip()]
    if not present:
        return None
    if len(present) != len(names):
        missing = [n for n in names if n not in present]
        raise ValueError(f"multi-host setup needs {', '.join(names)}; missing {', '.join(missing)}")
    try:
        num, pid = int(env[ENV_NUM_PROCESSES]), int(env[ENV_PROCESS_ID])
    except ValueError:
        raise ValueError(f"{ENV_NUM_PROCESSES} and {ENV_PROCESS_ID} must be integers, got "
                         f"{env[ENV_NUM_PROCESSES]!r}, {env[ENV_PROCESS_ID]!r}") from None
    if num < 1 or not 0 <= pid < num:
        raise ValueError(f"need {ENV_NUM_PROCESSES} >= 1 and 0 <= {ENV_PROCESS_ID} < {ENV_NUM_PROCESSES}, "
                         f"got {num}, {pid}")
    out = dict(coordinator_address=env[ENV_COORDINATOR].strip(), num_processes=num, process_id=pid)
    ids = env.get(ENV_LOCAL_DEVICE_IDS, "").strip()
    if ids:
        out["local_device_ids"] = [int(x) for x in ids.split(",") if x.strip()]
    return out


def init_distributed_from_env(environ=None) -> bool:
    """Call ``jax.distributed.initialize`` with the settings of :func:`distributed_env` if the
    environment asks for several processes; returns whether it did. Single process (1 in
    ``JAX_NUM_PROCESSES``) or no variables: returns False without touching jax."""
    kw = distributed_env(environ)
    if kw is None or kw["num_processes"] == 1:
        return False
    import jax
    jax.distributed.initialize(**kw)
    return True
