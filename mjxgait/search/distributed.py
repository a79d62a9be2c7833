"""Several processes, one run: JAX's own distributed runtime (``jax.distributed``).

A run of N processes is the same command started N times, each with the environment below
(``python -m mjxgait.sweep --processes N`` does it on one host; ``docs/distributed.md``
shows ``srun`` on a cluster)::

    JAX_COORDINATOR_ADDRESS=host0:12345  JAX_NUM_PROCESSES=N  JAX_PROCESS_ID=k   (k = 0 .. N-1)
    JAX_LOCAL_DEVICE_IDS=0,1             (optional: the GPUs of this host that process k uses)

:func:`init_distributed_from_env` joins them (``jax.distributed.initialize``; on CPUs with
Gloo's collectives) before anything else starts jax. Then:

- the search's mesh spans the devices of every process (:func:`mjxgait.search.sharding.resolve_devices`):
  a generation's population, or a portfolio's islands, is split over all of them, and every
  process holds the same replicated optimiser state, so the run is the one a single process
  makes over as many devices (``tests/test_multiprocess.py``);
- the processes check at the start that they run the same config (:func:`check_same`);
- only process 0 (:func:`is_leader`) writes the run folder and the checkpoint; a resume
  reads it in every process, so the folder must be one every process sees (the same path on
  a shared file system, as a cluster's home or scratch);
- a process that loses another (it died, or was killed) fails in its next collective, or at
  the latest after :data:`HEARTBEAT_S` seconds without the other's heartbeat; the command
  then prints one ``error:`` line and exits at once (:func:`lost_process_message`,
  :func:`mjxgait.cli.common.run_main`), leaving the last checkpoint as it was.

Without the environment variables nothing happens and jax stays one process (the default
of every command).
"""
from __future__ import annotations

import hashlib
import os

ENV_COORDINATOR = "JAX_COORDINATOR_ADDRESS"
ENV_NUM_PROCESSES = "JAX_NUM_PROCESSES"
ENV_PROCESS_ID = "JAX_PROCESS_ID"
ENV_LOCAL_DEVICE_IDS = "JAX_LOCAL_DEVICE_IDS"
#: Seconds without a heartbeat after which the runtime declares a process lost.
HEARTBEAT_S = 20
#: Seconds the processes wait for each other when they end (the leader may still write
#: figures and a video while the others are done).
SHUTDOWN_S = 3600
#: Seconds every process waits for all N to join at the start.
JOIN_S = 300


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
    """Join the run's processes (``jax.distributed.initialize``, Gloo collectives on CPUs,
    :data:`HEARTBEAT_S`, :data:`SHUTDOWN_S`, :data:`JOIN_S`) if the environment asks for
    several; returns whether it did. One process (1 in ``JAX_NUM_PROCESSES``) or no
    variables: returns False without touching jax. Call it before anything starts jax's
    backend."""
    kw = distributed_env(environ)
    if kw is None or kw["num_processes"] == 1:
        return False
    import jax
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.config.update("jax_enable_preemption_service", False)
    jax.distributed.initialize(**kw, heartbeat_timeout_seconds=HEARTBEAT_S,
                               shutdown_timeout_seconds=SHUTDOWN_S, initialization_timeout=JOIN_S)
    return True


def active() -> bool:
    """Whether this process is one of several joined by :func:`init_distributed_from_env`
    (cheap: never imports or starts jax)."""
    import sys
    mod = sys.modules.get("jax._src.distributed")
    return mod is not None and mod.global_state.client is not None and mod.global_state.num_processes > 1


def process_index() -> int:
    """This process's number (0 without several processes)."""
    if not active():
        return 0
    import jax
    return jax.process_index()


def process_count() -> int:
    """How many processes run this run (1 without several)."""
    if not active():
        return 1
    import jax
    return jax.process_count()


def is_leader() -> bool:
    """Whether this process writes the run's files: process 0, or the only process."""
    return process_index() == 0


_BARRIERS = [0]


def barrier(what: str = "") -> None:
    """Wait until every process of the run reaches this point (the runtime's coordination
    service, up to :data:`JOIN_S` seconds; no collective, so no 30-s limit of Gloo's). Every
    process must pass the same sequence of barriers. A no-op in one process.

    Why: Gloo sets up a program's CPU collectives at its first run and waits only 30 s for
    the other processes, while the processes may arrive far apart: process 0 loads its
    programs from the compilation cache, the others (which cannot write that cache) compile
    them. So every process compiles first, meets the others here, then runs
    (:func:`mjxgait.search.sharding.jit_sharded`)."""
    if not active():
        return
    from jax._src import distributed as runtime      # the client jax.distributed.initialize made
    _BARRIERS[0] += 1
    runtime.global_state.client.wait_at_barrier(f"mjxgait-{_BARRIERS[0]}-{what}", JOIN_S * 1000)


def check_same(text: str, what: str = "config") -> None:
    """Raise ConfigError unless every process passed the same ``text`` (e.g. the resolved
    config as TOML): its SHA-256 is gathered from all processes and compared with process
    0's. A no-op in one process. Every process must call it (a collective)."""
    if not active():
        return
    import numpy as np
    from jax.experimental import multihost_utils
    from mjxgait.core.errors import ConfigError
    digest = np.frombuffer(hashlib.sha256(text.encode()).digest(), np.uint8)
    barrier("start")
    every = np.asarray(multihost_utils.process_allgather(digest))
    other = [k for k in range(every.shape[0]) if not np.array_equal(every[k], every[0])]
    if other:
        raise ConfigError(f"the {every.shape[0]} processes of this run were started with different {what}s: "
                          f"process{'es' if len(other) > 1 else ''} {', '.join(map(str, other))} "
                          f"differ{'' if len(other) > 1 else 's'} from process 0; start every process "
                          f"with the same command")


def agree(value: int) -> int:
    """Process 0's ``value`` (a bool or small int) in every process: a decision that rests on
    the clock (a wall-time budget) is taken once, so no process stops while the others go on
    into the next collective. ``value`` itself in one process."""
    if not active():
        return value
    import numpy as np
    from jax.experimental import multihost_utils
    out = int(np.asarray(multihost_utils.broadcast_one_to_all(np.int32(int(value)))))
    return type(value)(out) if isinstance(value, bool) else out


def lost_process_message(e: BaseException) -> str | None:
    """The ``error:`` text for an exception that means another process of the run is gone
    (a failed collective, an unreachable coordinator), or None for any other exception."""
    text = f"{type(e).__name__}: {e}"
    signs = ("Gloo", "Connection reset", "Connection refused", "heartbeat", "UNAVAILABLE",
             "coordination service", "Socket closed", "DEADLINE_EXCEEDED")
    if not any(s in text for s in signs):
        return None
    first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return (f"process {process_index()} of {process_count()} lost another process of this run "
            f"({first[:160]})")
