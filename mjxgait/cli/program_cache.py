"""The program cache of the command-line runs and the Python API (:func:`compile_step`).

jax's persistent cache stores only XLA's compile; tracing and lowering an MJX rollout still
take 15-30 s on a CPU each run. :func:`compile_step` with a ``fingerprint`` stores the whole
compiled executable (``jax.experimental.serialize_executable``) in the compilation cache
folder, keyed by the fingerprint (the resolved config: :func:`program_fingerprint`), a digest
of the package's files, models and configs, the jax / jaxlib / mujoco versions, the backend
and devices, ``XLA_FLAGS`` / ``JAX_*`` settings and the argument shapes, and loads it the next
time instead of tracing. Any change of code, model, config, version or flags gives a new key;
the newest :data:`PROGRAMS_KEPT` programs are kept. A program is stored only after a fresh
process has loaded and run it once (a loaded program lacks what lowering sets up in a
process, e.g. the CPU LAPACK kernels, which :func:`_init_custom_calls` provides; one that
still fails there is marked ``.bad``). Like jax's own cache, the folder is trusted: a stored
program is loaded and run as it is. :func:`rollout_compiler` hands the reports
(:func:`mjxgait.output.report.evaluate_one`) the ``compile_step`` of one experiment."""
from __future__ import annotations

import functools
import hashlib
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

from mjxgait.cli.progress import expect_text, remember_seconds

_PKG = Path(__file__).resolve().parents[1]   # the mjxgait package folder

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
    (module docstring): in the compilation cache folder (``$JAX_COMPILATION_CACHE_DIR``, else
    jax's ``jax_compilation_cache_dir``; :func:`mjxgait.cli.common.use_compile_cache` sets
    them); None without one."""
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
from mjxgait.cli.program_cache import _read_program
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


def compile_step(say, key: str, jitted, *args, fingerprint: str | None = None):
    """AOT-compile ``jitted`` for ``args`` saying so through ``say`` (a
    :class:`~mjxgait.cli.progress.Progress`), with the time it took last time for ``key``;
    returns the compiled callable. With a ``fingerprint`` (everything the program depends on
    besides the code and ``args``' shapes) the program cache is used: a stored program is
    loaded instead of traced and compiled; a new one is stored after a fresh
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


def program_fingerprint(ex) -> str | None:
    """What the compiled rollout of experiment ``ex`` depends on beyond the code, for
    :func:`compile_step`: the resolved config, the rollout settings and the bytes of every
    file a config value names. None (no caching) for a model outside the package's
    ``models/`` folder, whose included files the cache could not watch. Only for an ``ex``
    straight from ``build_experiment(ex.cfg)``."""
    from mjxgait.core.resources import is_model_path, models_dir
    from mjxgait.scenario.config import to_toml
    m = Path(ex.cfg.model)
    if is_model_path(m):
        if m.resolve().parent != models_dir().resolve():
            return None

    def strings(v):
        if isinstance(v, dict):
            return [x for w in v.values() for x in strings(w)]
        if isinstance(v, (list, tuple)):
            return [x for w in v for x in strings(w)]
        return [v] if isinstance(v, str) and v else []
    files = sorted({Path(v) for v in strings(ex.cfg.to_dict()) if Path(v).is_file()})
    named = "".join(f"\n{f}: {hashlib.sha256(f.read_bytes()).hexdigest()}" for f in files)
    return to_toml(ex.cfg) + "\n" + repr(ex.sim_cfg) + named


def rollout_compiler(ex, say):
    """The ``compile_step(key, jitted, *args) -> compiled`` that
    :func:`mjxgait.output.report.evaluate_one` takes, for experiment ``ex`` (straight from
    ``build_experiment(ex.cfg)``, as the CLIs build it): :func:`compile_step` through ``say``
    (a :class:`~mjxgait.cli.progress.Progress`) with the program cache of
    :func:`program_fingerprint`. Without a fingerprint and with a quiet ``say`` it returns
    ``jitted`` unchanged (compiled on its first call)."""
    fingerprint = program_fingerprint(ex)

    def step(key, jitted, *args):
        if getattr(say, "quiet", False) and fingerprint is None:
            return jitted
        return compile_step(say, key, jitted, *args, fingerprint=fingerprint)
    return step
