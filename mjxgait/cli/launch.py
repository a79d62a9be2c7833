"""Several processes for one sweep or portfolio: ``--processes N`` on one host, or the
environment of :mod:`mjxgait.search.distributed` set by a cluster's launcher (``srun``).

``python -m mjxgait.sweep CONFIG --out DIR --processes N`` starts N copies of the same command
on this host (:func:`launch_local`), joined through a coordinator on the loopback address
(``127.0.0.1``, a free port). Each copy gets ``JAX_NUM_PROCESSES=N`` and its
``JAX_PROCESS_ID``; on a host with GPUs (``CUDA_VISIBLE_DEVICES``, else ``nvidia-smi -L``)
each gets its share of them, on a CPU each has the devices ``XLA_FLAGS`` gives it. Process 0
talks to the terminal; the others run ``--quiet``, and the runtime's own log lines of theirs
are dropped. If a process fails, the others are given :data:`GRACE_S` seconds to end by
themselves (they do at their next collective, or after the runtime's heartbeat timeout),
then stopped; the command prints one ``error:`` line and exits non-zero. Ctrl-C stops all.

A process started with that environment (by this launcher or by ``srun``) joins the others
in :func:`join` before jax starts: the run needs ``--out`` (every process must name the same
folder), and every process but 0 prints no progress. Imports no jax itself.
"""
from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

#: Seconds the other processes get to end by themselves once one failed (the runtime's
#: heartbeat timeout, :data:`mjxgait.search.distributed.HEARTBEAT_S`, plus a margin).
GRACE_S = 40
#: The C++ runtime's own log lines (absl/glog: ``E1224 22:26:04.28 ...``, their continuations,
#: Gloo's connection lines) that the launcher drops from processes 1 .. N-1.
RUNTIME_LOG = re.compile(r"^([EWIF]\d{4} \d\d:\d\d:\d\d|\[Gloo\]|Additional GRPC error|:UNKNOWN:|\*\*\* |    @ |"
                         r"RPC: |Barrier result|This suggests|The tasks have|\d+$)")


def add_process_args(ap) -> None:
    """``--processes N``."""
    ap.add_argument("--processes", type=int, default=None, metavar="N",
                    help="run as N processes on this host, joined by jax.distributed (each with its "
                         "share of the GPUs, or the CPU devices XLA_FLAGS gives it); the population, "
                         "or the islands, split over all their devices; needs --out. Across hosts, "
                         "set the JAX_* environment instead (docs/distributed.md)")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _gpus(environ) -> list[str]:
    """The GPU ids this host shows (``CUDA_VISIBLE_DEVICES``, else ``nvidia-smi -L``), or []."""
    vis = environ.get("CUDA_VISIBLE_DEVICES")
    if vis is not None:
        return [x for x in vis.split(",") if x.strip()]
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return [str(i) for i, line in enumerate(out.splitlines()) if line.startswith("GPU ")]


def process_envs(n: int, environ=None, port: int | None = None) -> list[dict]:
    """The environment of each of ``n`` local processes: the coordinator on 127.0.0.1,
    ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID`` and, with GPUs, ``CUDA_VISIBLE_DEVICES`` (an
    equal share each; ValueError if they do not split)."""
    environ = dict(os.environ if environ is None else environ)
    port = port or _free_port()
    gpus = _gpus(environ)
    if gpus and len(gpus) % n:
        raise ValueError(f"--processes {n}: the {len(gpus)} GPUs of this host do not split into {n} equal shares")
    envs = []
    for k in range(n):
        e = dict(environ, JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}", JAX_NUM_PROCESSES=str(n),
                 JAX_PROCESS_ID=str(k), PYTHONUNBUFFERED="1")
        if gpus:
            share = len(gpus) // n
            e["CUDA_VISIBLE_DEVICES"] = ",".join(gpus[k * share:(k + 1) * share])
        envs.append(e)
    return envs


def _relay(stream, k: int, errors: list) -> None:
    """Forward process ``k``'s stderr, less the runtime's log lines; keep its ``error:`` lines."""
    for line in iter(stream.readline, ""):
        if line.startswith("error:"):
            errors.append(line.strip())
        elif not RUNTIME_LOG.match(line):
            sys.stderr.write(f"[process {k}] {line}")
            sys.stderr.flush()


def launch_local(module: str, argv: list[str], n: int, out: Path, *, grace_s: float = GRACE_S) -> int:
    """Run ``python -m module *argv`` as ``n`` joined processes on this host (module
    docstring); returns the exit code: 0 when all succeeded, process 0's code when it failed
    with its own ``error:`` line, else 3 after one ``error:`` line of the launcher's."""
    try:
        envs = process_envs(n)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    procs, errors, relays = [], {}, []
    for k, env in enumerate(envs):
        cmd = [sys.executable, "-m", module, *argv, *(["--quiet"] if k and "--quiet" not in argv else [])]
        p = subprocess.Popen(cmd, env=env, stderr=None if k == 0 else subprocess.PIPE, text=True)
        procs.append(p)
        if k:
            errors[k] = []
            t = threading.Thread(target=_relay, args=(p.stderr, k, errors[k]), daemon=True)
            t.start()
            relays.append(t)
    failed_at, first = None, None
    try:
        while any(p.poll() is None for p in procs):
            if failed_at is None and any(p.poll() not in (None, 0) for p in procs):
                failed_at = time.monotonic()
                first = next(i for i, p in enumerate(procs) if p.poll() not in (None, 0))
            if failed_at is not None and time.monotonic() - failed_at > grace_s:
                for p in procs:
                    if p.poll() is None:
                        p.kill()
            time.sleep(0.1)
    except KeyboardInterrupt:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                p.kill()
        print(f"[mjxgait] interrupted; continue with --resume {out}", file=sys.stderr)
        return 130
    for t in relays:
        t.join(timeout=5)
    codes = [p.returncode for p in procs]
    if all(c == 0 for c in codes):
        return 0
    if codes[0] in (2, 3, 130):           # process 0 said what happened in its own error: line
        return codes[0]
    k = first if first is not None else next(i for i, c in enumerate(codes) if c != 0)    # the first to fail
    how = f"signal {-codes[k]}" if codes[k] < 0 else f"code {codes[k]}"
    said = next(iter(errors.get(k, [])), "")
    said = f" ({said[len('error:'):].strip()})" if said else ""
    ckpt = f"; the last checkpoint in {out} stands: continue with --resume {out}" if _holds_run(out) else ""
    print(f"error: process {k} of {n} ended with {how}{said}; the other processes were stopped{ckpt}",
          file=sys.stderr)
    return 3


def _holds_run(out: Path) -> bool:
    return (Path(out) / "checkpoint.npz").is_file() or (Path(out) / "portfolio.npz").is_file()


def join(args, ap) -> bool:
    """In a process started with the environment of :mod:`mjxgait.search.distributed`: check
    that the command names its run folder, join the other processes
    (:func:`~mjxgait.search.distributed.init_distributed_from_env`) and quiet every process but
    0 (``args.quiet``). Returns whether this process is one of several. Call it after the
    command's own checks and :func:`~mjxgait.cli.common.setup_jax_env`, before jax starts."""
    from mjxgait.core.errors import ConfigError
    from mjxgait.search.distributed import distributed_env, init_distributed_from_env
    try:
        env = distributed_env()
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if env is None or env["num_processes"] == 1:
        return False
    if getattr(args, "processes", None):
        raise ConfigError("--processes starts the processes itself; drop it where JAX_PROCESS_ID is set")
    if args.out is None and getattr(args, "resume", None) is None:
        raise ConfigError("a run of several processes needs --out DIR (the same folder in every process)")
    init_distributed_from_env()
    if env["process_id"] != 0:
        args.quiet = True
    return True


def local_argv(argv: list[str], out: Path) -> list[str]:
    """The command line each local process runs: ``argv`` without ``--processes N``, with
    ``--out out`` when the run folder was not named (every process must use the same)."""
    rest, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a == "--processes":
            skip = True
            continue
        if a.startswith("--processes="):
            continue
        rest.append(a)
    if "--out" not in rest and not any(a.startswith("--out=") for a in rest) and \
            "--resume" not in rest and not any(a.startswith("--resume=") for a in rest):
        rest += ["--out", str(out)]
    return rest
