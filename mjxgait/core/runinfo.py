"""Provenance and progress helpers of the command-line runs: the code version, the units of
the ``summary.json`` entries, rounded numbers for printing, one-line progress messages, a
memory of how long the last compile of a program took (to say what to expect) and the
program cache of :func:`compile_step`.

The program cache: jax's persistent cache stores only XLA's compile; tracing and lowering
an MJX rollout still take 15-30 s on a CPU each run. :func:`compile_step` with a
``fingerprint`` stores the whole compiled executable (``jax.experimental.
serialize_executable``) in the compilation cache folder, keyed by the fingerprint (the
resolved config), a digest of the package's files, models and configs, the jax / jaxlib / mujoco
versions, the backend and devices, ``XLA_FLAGS`` / ``JAX_*`` settings and the argument
shapes, and loads it the next time instead of tracing. Any change of code, model, config,
version or flags gives a new key; the newest :data:`PROGRAMS_KEPT` programs are kept. A
program is stored only after a fresh process has loaded and run it once (a loaded program
lacks what lowering sets up in a process, e.g. the CPU LAPACK kernels, which
:func:`_init_custom_calls` provides; one that still fails there is marked ``.bad``). Like
jax's own cache, the folder is trusted: a stored program is loaded and run as it is."""
from __future__ import annotations

import functools
import hashlib
import json
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

_PKG = Path(__file__).resolve().parents[1]   # the mjxgait package folder

# Units of the summary.json entries written by simulate (and the sweep's best/); fractions
# and similarities are dimensionless ("1").
SUMMARY_UNITS = {
    "distance_m": "m", "speed_m_s": "m/s", "fall_time_s": "s", "duration_s": "s",
    "period_s": "s (stride period)", "stride_length_m": "m", "cadence_steps_min": "steps/min",
    "double_support": "1 (fraction of the stride with both feet loaded)",
    "step_asymmetry": "1 (|1 - 2 f|, f = phase of the opposite foot contact)",
    "xcorr_period_s": "s", "xcorr_phase_s": "s", "cpg_frequency_hz": "Hz",
    "xcorr": "1 (normalised cross-correlation with the human reference)",
    "work_pos_j": "J (positive muscle work)", "wall_s": "s (wall clock)",
    "fitness": "1 (weighted objective, higher is better)",
    "trajectory.npz": "t s; pelvis_x/z m; pelvis_vx/vz m/s; trunk_angle, joint_angles rad; "
                      "excitation, activation 1; muscle_force N; muscle_power W; "
                      "grf_heel/grf_toe body weights (BW); qpos MuJoCo generalised coordinates (m, rad)",
}
SWEEP_UNITS = {"best_score": "1 (fitness, higher is better)", "wall_s": "s (wall clock)",
               "optimizer_wall_s": "s (wall clock)", "sim_seconds": "s (simulated time, all rollouts)"}


def code_version() -> str:
    """``git describe --always --dirty --tags`` of the checkout the package runs from, else
    the installed package's version."""
    repo = _PKG.parent
    if (repo / ".git").exists():
        try:
            r = subprocess.run(["git", "-C", str(repo), "describe", "--always", "--dirty", "--tags"],
                               capture_output=True, text=True, timeout=5)
            if r.returncode == 0 and r.stdout.strip():
                return "git:" + r.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    try:
        from importlib.metadata import version
        return version("mjxgait")
    except Exception:          # not installed (plain PYTHONPATH checkout)
        from mjxgait.core.version import __version__
        return __version__


def provenance(seed: int) -> dict:
    """``seed`` (the config's), ``code_version``, ``versions`` (jax, jaxlib, mujoco,
    mujoco-mjx: :mod:`mjxgait.core.versions`) and ``units`` for a summary."""
    from mjxgait.core.versions import installed_versions
    return {"seed": seed, "code_version": code_version(), "versions": installed_versions(),
            "units": SUMMARY_UNITS}


def r4(x, sig: int = 4):
    """A number rounded to ``sig`` significant digits for printing (None/bool/str as is)."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    try:
        return float(f"{float(x):.{sig}g}")
    except (TypeError, ValueError):
        return x


class Progress:
    """``[mjxgait] ...`` lines on stderr (stdout stays for results); silent if ``quiet``."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(f"[mjxgait] {msg}", file=sys.stderr, flush=True)

    def step(self, msg: str):
        """Context manager: ``msg ...`` then ``msg: done in X s``."""
        return _Step(self, msg)


class _Step:
    def __init__(self, say: Progress, msg: str):
        self.say, self.msg = say, msg

    def __enter__(self):
        self.t0 = time.perf_counter()
        self.say(f"{self.msg} ...")
        return self

    def __exit__(self, exc_type, *a):
        self.seconds = time.perf_counter() - self.t0
        if exc_type is None:
            self.say(f"{self.msg}: done in {self.seconds:.3g} s")
        return False


def _times_file() -> Path:
    base = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(Path.home() / ".cache" / "mjxgait" / "jax")
    return Path(base) / "mjxgait_compile_times.json"


def expected_seconds(key: str) -> float | None:
    """How long ``key`` (a program's description) took last time, if known."""
    try:
        return float(json.loads(_times_file().read_text())[key])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def remember_seconds(key: str, seconds: float) -> None:
    """Store ``seconds`` for ``key`` (best effort; a read-only cache is ignored)."""
    p = _times_file()
    try:
        d = json.loads(p.read_text()) if p.is_file() else {}
        d[key] = round(float(seconds), 2)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(p.name + f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(d, indent=0, sort_keys=True))
        os.replace(tmp, p)
    except (OSError, ValueError):
        pass


def expect_text(key: str) -> str:
    s = expected_seconds(key)
    return (f"last time {s:.3g} s; faster when the compilation cache holds it" if s is not None
            else "first time: typically 30-120 s on a CPU; cached afterwards")


PROGRAMS_KEPT = 16


@functools.lru_cache(maxsize=None)
def code_digest() -> str:
    """sha256 of every file of the package and of its models and sweeps folders (names and
    bytes)."""
    from mjxgait.core.resources import models_dir, sweeps_dir
    h = hashlib.sha256()
    for root in (_PKG, models_dir(), sweeps_dir()):
        for f in sorted(root.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def program_path(key: str, fingerprint: str, args) -> Path | None:
    """Where the program cache keeps the compiled ``key`` for ``fingerprint`` and ``args``
    (module docstring); None without a compilation cache folder."""
    import jax
    folder = os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir
    if not folder:
        return None
    from mjxgait.core.versions import installed_versions
    env = sorted((k, v) for k, v in os.environ.items()
                 if k.startswith(("JAX_", "XLA_")) and k != "JAX_COMPILATION_CACHE_DIR")
    shapes = [(tuple(a.shape), str(a.dtype)) for a in jax.tree_util.tree_leaves(args)]
    parts = (key, fingerprint, code_digest(), sorted(installed_versions().items()), jax.default_backend(),
             [d.device_kind for d in jax.devices()], env, bool(jax.config.jax_enable_x64), shapes)
    digest = hashlib.sha256(repr(parts).encode()).hexdigest()[:32]
    return Path(folder) / f"mjxgait-program-{digest}.pkl"


def _init_custom_calls() -> None:
    """What lowering would have set up and a loaded program needs: jaxlib's CPU LAPACK
    kernels (MJX's solver calls them; uninitialised, a loaded program crashes)."""
    try:
        from jax._src.lax import linalg
        linalg.initialize_lapack()
    except (ImportError, AttributeError):             # another jax: initialise through a lowering
        import jax
        import jax.numpy as jnp
        jax.jit(jnp.linalg.cholesky).lower(jnp.eye(2)).compile()


def _read_program(path: Path):
    """(compiled program, argument shapes) stored at ``path``, or None if it cannot be loaded."""
    try:
        import jax
        from jax.experimental import serialize_executable
        blob, in_tree, out_tree, ids, shapes = pickle.loads(path.read_bytes())
        by_id = {d.id: d for d in jax.devices()}
        _init_custom_calls()
        compiled = serialize_executable.deserialize_and_load(blob, in_tree, out_tree,
                                                             execution_devices=[by_id[i] for i in ids])
        return compiled, shapes
    except Exception:                                 # absent, truncated, other jaxlib: compile anew
        return None


_CHECK = """
import sys
sys.path.insert(0, {root!r})
import jax, jax.numpy as jnp
from pathlib import Path
from mjxgait.core.runinfo import _read_program
got = _read_program(Path(sys.argv[1]))
if got is None:
    sys.exit(3)
jax.block_until_ready(got[0](*[jnp.zeros(s, d) for s, d in got[1]]))
"""


def _save_program(path: Path, compiled, args) -> bool:
    """Store ``compiled`` at ``path`` once a fresh process has loaded and run it (a program
    that crashes there is marked ``.bad`` and never stored); keep the newest PROGRAMS_KEPT.
    Best effort: False if not stored."""
    import jax
    bad = path.with_suffix(".bad")
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    try:
        from jax.experimental import serialize_executable
        first = jax.tree_util.tree_leaves(compiled.input_shardings)[0]      # the devices it runs on, in order
        ids = [d.id for d in getattr(first, "_device_assignment", None) or sorted(first.device_set, key=lambda d: d.id)]
        shapes = [(tuple(a.shape), str(a.dtype)) for a in jax.tree_util.tree_leaves(args)]
        data = pickle.dumps((*serialize_executable.serialize(compiled), ids, shapes))
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        env = {**os.environ, "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
        r = subprocess.run([sys.executable, "-c", _CHECK.format(root=str(_PKG.parent)), str(tmp)],
                           env=env, capture_output=True, timeout=900)
        if r.returncode != 0:
            bad.write_text(f"a fresh process could not run the stored program (exit {r.returncode})\n")
            return False
        os.replace(tmp, path)
        old = sorted(path.parent.glob("mjxgait-program-*.pkl"), key=lambda f: f.stat().st_mtime)
        for f in old[:-PROGRAMS_KEPT]:
            f.unlink(missing_ok=True)
        return True
    except Exception:                                 # not serialisable, read-only cache: no caching
        return False
    finally:
        tmp.unlink(missing_ok=True)


def compile_step(say: Progress, key: str, jitted, *args, fingerprint: str | None = None):
    """AOT-compile ``jitted`` for ``args`` saying so (with the time it took last time for
    ``key``); returns the compiled callable. With a ``fingerprint`` (everything the program
    depends on besides the code and ``args``' shapes) the program cache is used: a stored
    program is loaded instead of traced and compiled; a new one is stored after a fresh
    process has run it once (module docstring)."""
    path = program_path(key, fingerprint, args) if fingerprint is not None else None
    if path is not None and path.is_file():
        t0 = time.perf_counter()
        got = _read_program(path)
        if got is not None:
            os.utime(path)                            # newest first when pruning
            say(f"loaded {key}, compiled, from the program cache in {time.perf_counter() - t0:.3g} s")
            return got[0]
    say(f"compiling {key} ({expect_text(key)}) ...")
    t0 = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    s = time.perf_counter() - t0
    remember_seconds(key, s)
    say(f"compiled in {s:.3g} s")
    if path is not None and not path.with_suffix(".bad").exists():
        t0 = time.perf_counter()
        if _save_program(path, compiled, args):
            say(f"stored it in the program cache (checked in a fresh process, {time.perf_counter() - t0:.3g} s); "
                f"the next run loads it")
    return compiled
