"""Two real ``jax.distributed`` processes on localhost (127.0.0.1), 2 virtual CPU devices each,
joined by Gloo's collectives (:mod:`mjxgait.search.distributed`): one sharded run over the 4
devices gives the history and best of one process on 4 devices and of one process on 1 device,
for the sphere cases of ``tests/test_distributed.py`` and for a tiny rollout (``single_joint``,
0.05 s, population 8) through ``python -m mjxgait.sweep --processes 2``; only process 0
writes; a resume across processes continues the same run; a portfolio's islands split over
the processes keep their results; a process that dies makes the other exit with one
``error:`` line within a stated time, the checkpoint intact; a config that differs between the
processes is refused at the start. Every process runs under a timeout."""
from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mjxgait.search.distributed import HEARTBEAT_S

#: Seconds a survivor may take to exit once the other process died: the runtime's heartbeat
#: timeout plus start-up slack (it usually fails at once, in its next collective).
EXIT_WITHIN_S = HEARTBEAT_S + 40
RUN_S = 600                      # any one process: its timeout
#: The spawned processes run at a lower priority: in CI the other test worker shares the cores
#: (``nice`` execs the command, so a process's pid is its Python's).
NICE = ["nice", "-n", "10"] if shutil.which("nice") else []
TINY = ["--set", "duration_s=0.05", "--set", "optimizer.population=8", "--set", "objective.weights={effort=-1.0}",
        "--set", "output.figures=false", "--no-video"]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: The processes' own compilation cache, apart from the suite's (``tests/conftest.py``): what
#: they compile stays out of the folder the test workers read and write at the same time.
CACHE = Path(tempfile.gettempdir()) / f"mjxgait-multiprocess-cache-{os.getuid()}"


def _env(devices: int, process: int | None = None, n: int = 2, port: int | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_PROCESS") and
           k not in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES")}
    flags = " ".join(f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f)
    env.update(JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1", JAX_COMPILATION_CACHE_DIR=str(CACHE),
               XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count={devices}".strip())
    if process is not None:
        env.update(JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}", JAX_NUM_PROCESSES=str(n), JAX_PROCESS_ID=str(process))
    return env


def pair(cmds: list[list[str]], cwd, timeout: float = RUN_S) -> list[subprocess.CompletedProcess]:
    """Run ``cmds[k]`` as process k of ``len(cmds)`` (2 devices each); all are killed on timeout."""
    port = _port()
    procs = [subprocess.Popen([*NICE, sys.executable, *c], env=_env(2, k, len(cmds), port), cwd=cwd, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for k, c in enumerate(cmds)]
    return [_finish(p, timeout) for p in procs]


def _finish(p: subprocess.Popen, timeout: float) -> subprocess.CompletedProcess:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"a process ran past {timeout} s: {err[-2000:]}")
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def one(cmd: list[str], cwd, devices: int) -> subprocess.CompletedProcess:
    p = subprocess.run([*NICE, sys.executable, *cmd], env=_env(devices), cwd=cwd, text=True, capture_output=True,
                       timeout=RUN_S)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


def error_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("error:")]


# -- the sphere cases -------------------------------------------------------------------------
SPHERE = textwrap.dedent(r'''
    import json, sys
    from mjxgait.search.distributed import init_distributed_from_env
    init_distributed_from_env()
    import jax, jax.numpy as jnp, numpy as np
    from mjxgait.search.cmaes import CMAConfig
    from mjxgait.search.driver import run_cmaes
    from mjxgait.core.params import Param, ParamSpec

    spec = ParamSpec(tuple(Param(f"g.x{i}", 2.0, -3.0, 5.0) for i in range(6)))
    sphere = lambda th: -jnp.sum((th - 1.0) ** 2, axis=-1)
    nan_some = lambda th: jnp.where(th[:, 0] > 2.0, jnp.nan, sphere(th))
    with_mask = lambda th: (-jnp.sum(jnp.abs(th - 0.5), axis=-1), th[:, 1] < 1.0)
    out = {"devices": len(jax.devices()), "processes": jax.process_count()}
    for name, fn, kw in (("sphere", sphere, {}),
                         ("sphere_ipop", sphere, dict(restarts=1, tol_fun=1e9, stall_generations=3)),
                         ("nan", nan_some, {}),
                         ("mask_sep", with_mask, dict(strategy="sep_cma", chunk=1))):
        cfg = CMAConfig(sigma_init=0.2, population=8, generations=8, seed=3, devices=int(sys.argv[1]), **kw)
        r = run_cmaes(fn, spec, cfg, progress=False)
        h = np.delete(np.asarray(r.history), 5, axis=1)          # wall_s differs
        out[name] = dict(theta=r.best_theta.tolist(), fit=float(r.best_fitness), hist=h.tolist(), pop=r.population)
    print(json.dumps(out))
''')


@pytest.fixture(scope="module")
def spheres(tmp_path_factory):
    d = tmp_path_factory.mktemp("sphere")
    (d / "sphere.py").write_text(SPHERE)
    last = lambda p: json.loads(p.stdout.strip().splitlines()[-1])        # noqa: E731
    runs = {"1 device": last(one(["sphere.py", "1"], d, 1)), "4 devices": last(one(["sphere.py", "0"], d, 4))}
    procs = pair([["sphere.py", "0"], ["sphere.py", "0"]], d)
    for p in procs:
        assert p.returncode == 0, p.stderr[-3000:]
    runs["2 x 2"], runs["2 x 2, process 1"] = last(procs[0]), last(procs[1])
    return runs


def test_two_processes_join_over_four_devices(spheres):
    assert (spheres["2 x 2"]["devices"], spheres["2 x 2"]["processes"]) == (4, 2)
    assert (spheres["4 devices"]["devices"], spheres["4 devices"]["processes"]) == (4, 1)


@pytest.mark.parametrize("case", ["sphere", "sphere_ipop", "nan", "mask_sep"])
def test_sphere_two_processes_as_one(spheres, case):
    ref = spheres["1 device"][case]
    for run in ("4 devices", "2 x 2", "2 x 2, process 1"):
        assert spheres[run][case] == ref, run                 # bit for bit: theta, fit, history, population
    assert sum(row[3] for row in ref["hist"]) > 0 or case not in ("nan", "mask_sep")   # failures happened


# -- a tiny rollout through the command -------------------------------------------------------
def _sweep(*args):
    return ["-m", "mjxgait.sweep", "single_joint", *TINY, *args]


def _history(d) -> list[list[str]]:
    rows = list(csv.reader(open(d / "history.csv")))
    wall = rows[0].index("wall_s")
    return [r[:wall] + r[wall + 1:] for r in rows]


ONE_PROCESS = textwrap.dedent(r'''
    import sys
    from mjxgait import run_sweep
    sets = sys.argv[1:]
    for out, devices in (("one", 1), ("four", 4)):       # one process: 1 device, then 4
        run_sweep("single_joint", out, sets=sets + [f"optimizer.devices={devices}"], progress=False, video=False)
''')


def _sets(args: list[str]) -> list[str]:
    return [args[i + 1] for i, a in enumerate(args) if a == "--set"]


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """One process on 1 device and on 4 (the Python API, one process for both), and two
    processes of 2 devices each (``--processes 2``) chained: 2 generations, then resumed
    across processes to 3."""
    d = tmp_path_factory.mktemp("sweeps")
    g3 = ["--set", "optimizer.generations=3"]
    (d / "one_process.py").write_text(ONE_PROCESS)
    one(["one_process.py", *_sets(TINY + g3)], d, 4)
    for cmd in (_sweep("--set", "optimizer.generations=2", "--out", "chained"),
                ["-m", "mjxgait.sweep", "--resume", "chained", *g3]):
        p = subprocess.run([*NICE, sys.executable, *cmd, "--processes", "2"], env=_env(2), cwd=d, text=True,
                           capture_output=True, timeout=RUN_S)
        assert p.returncode == 0, p.stderr[-3000:]
        assert not error_lines(p.stderr)
    return d


def test_rollout_two_processes_as_one_and_four_devices(sweeps):
    ref = _history(sweeps / "one")
    assert len(ref) == 4 and len({r[1] for r in ref[1:]}) > 1             # 3 generations; the fitness moves
    best = json.loads((sweeps / "one" / "best_params.json").read_text())["params"]
    for run in ("four", "chained"):
        assert _history(sweeps / run) == ref, run
        assert json.loads((sweeps / run / "best_params.json").read_text())["params"] == best, run


def test_only_process_0_writes_the_run_folder(sweeps):
    assert sorted(p.name for p in (sweeps / "chained").iterdir()) == sorted(p.name for p in (sweeps / "one").iterdir())
    s = json.loads((sweeps / "chained" / "summary.json").read_text())
    assert s["generations"] == 3 and s["population"] == 8


# -- a portfolio's islands over the processes -------------------------------------------------
def test_portfolio_islands_over_two_processes(tmp_path):
    """2 islands, 2 processes of 1 device each (one island per process), against one process."""
    args = ["-m", "mjxgait.portfolio", "single_joint", *[a for a in TINY if a != "--no-video"],
            "--set", "optimizer.islands=2", "--set", "optimizer.population=4", "--set", "optimizer.generations=2",
            "--set", "optimizer.verify_every=1"]
    one([*args, "--out", "one"], tmp_path, 1)
    env = _env(1)
    p = subprocess.run([*NICE, sys.executable, *args, "--out", "two", "--processes", "2"], env=env, cwd=tmp_path,
                       text=True, capture_output=True, timeout=RUN_S)
    assert p.returncode == 0, p.stderr[-3000:]
    a, b = (json.loads((tmp_path / r / "best_params.json").read_text()) for r in ("one", "two"))
    assert a == b and all(i["params"] is not None for i in a["islands"])
    ha, hb = (list(csv.DictReader(open(tmp_path / r / "history.csv"))) for r in ("one", "two"))
    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]    # noqa: E731
    assert drop(ha) == drop(hb) and len(ha) == 2 * 2
    s = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert s["calls"][-1]["devices"] == 2 and s["calls"][-1]["processes"] == 2


# -- failures -------------------------------------------------------------------------------
@pytest.mark.parametrize("victim", [1, 0])
def test_a_dead_process_ends_the_other_with_one_error_line(tmp_path, victim):
    """Process ``victim`` is killed (SIGKILL) after 2 generations; the other exits within
    :data:`EXIT_WITHIN_S` with one ``error:`` line; the checkpoint reads and resumes.
    Process 1 names another run folder, which must stay unwritten."""
    from mjxgait.search.checkpoint import read_checkpoint_meta
    port = _port()
    long = ["--set", "optimizer.generations=10000", "--set", "optimizer.checkpoint_every=1"]
    procs = [subprocess.Popen([*NICE, sys.executable, *_sweep(*long, "--out", out)], env=_env(2, k, 2, port), cwd=tmp_path,
                              text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for k, out in enumerate(("run", "elsewhere"))]
    hist = tmp_path / "run" / "history.csv"
    t0 = time.monotonic()
    while not (hist.is_file() and len(hist.read_text().splitlines()) >= 3):
        assert time.monotonic() - t0 < RUN_S and all(p.poll() is None for p in procs), procs[0].stderr.read()[-3000:] \
            if procs[0].poll() is not None else "timeout"
        time.sleep(0.5)
    procs[victim].send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    survivor = procs[1 - victim]
    r = _finish(survivor, EXIT_WITHIN_S)
    waited = time.monotonic() - t_kill
    _finish(procs[victim], 30)
    assert waited < EXIT_WITHIN_S
    assert r.returncode == 3, r.stderr[-3000:]
    lines = error_lines(r.stderr)
    assert len(lines) == 1 and "lost another process" in lines[0], r.stderr[-3000:]
    if victim == 1:
        assert "--resume run" in lines[0]
    assert not (tmp_path / "elsewhere").exists()
    meta = read_checkpoint_meta(tmp_path / "run" / "checkpoint.npz")          # intact
    done = int(meta["generation"])
    assert done >= 2
    if victim == 0:
        return                                    # the resume across processes: victim 1 (and `sweeps`)
    before = _history(tmp_path / "run")[:done + 1]
    p = subprocess.run([*NICE, sys.executable, "-m", "mjxgait.sweep", "--resume", "run", "--set",
                        f"optimizer.generations={done + 1}", "--processes", "2"], env=_env(2), cwd=tmp_path,
                       text=True, capture_output=True, timeout=RUN_S)
    assert p.returncode == 0, p.stderr[-3000:]
    after = _history(tmp_path / "run")
    assert len(after) == done + 2 and after[:done + 1] == before


def test_a_config_that_differs_between_processes_is_refused(tmp_path):
    procs = pair([_sweep("--out", "run"), _sweep("--set", "seed=7", "--out", "run")], tmp_path)
    for p in procs:
        assert p.returncode == 2, p.stderr[-3000:]
        lines = error_lines(p.stderr)
        assert len(lines) == 1 and "different configs" in lines[0] and "process 1" in lines[0], p.stderr[-3000:]
    assert not (tmp_path / "run").exists()


def test_several_processes_need_a_run_folder(tmp_path):
    procs = pair([_sweep(), _sweep()], tmp_path, timeout=120)
    for p in procs:
        assert p.returncode == 2 and error_lines(p.stderr) == [
            "error: a run of several processes needs --out DIR (the same folder in every process)"], p.stderr
    assert not (tmp_path / "runs").exists()
