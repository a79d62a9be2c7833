"""Shared pytest setup: CPU-friendly XLA flags and a persistent compilation cache (set
before jax is imported), and a session-scoped ``gait2d`` model fixture."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: XLA's LLVM back end at -O0: the suite is compile-bound (short rollouts), and this cuts a
#: rollout's compile by about 40 % on a 2-core CPU (single_joint + test_sim fall test: 104 s
#: -> 64 s, measured 2026-12-18) with no loss on the longest rollouts (the 10-s muscle8 walk:
#: 46 s either way). Results agree within every tolerance of the suite but not to the bit: the
#: tests that compare with bits recorded at the default level rerun themselves at it
#: (:func:`rerun_at_default_xla`). ``MJXGAIT_TEST_DEFAULT_XLA=1`` runs the suite at the default.
FAST_COMPILE = "--xla_backend_optimization_level=0"
_flags = ["--xla_cpu_enable_concurrency_optimized_scheduler=false"]   # avoids CPU deadlocks
if os.environ.get("MJXGAIT_TEST_DEFAULT_XLA") != "1":
    _flags.append(FAST_COMPILE)
for _flag in _flags:
    if _flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _flag).strip()
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(REPO / ".jax_cache"))

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def locked(names) -> bool:
    """The installed versions of the distributions ``names`` are the lock's (constraints.txt):
    the condition for the tests that compare with bits recorded under the lock."""
    from mjxgait.core import versions
    lock = versions.read_lock(REPO / "constraints.txt")
    have = versions.installed_versions(names)
    return all(have[n] == lock.get(n) for n in names)


def cpu_id() -> str:
    """This CPU as XLA's CPU back end compiles for it: vendor, model name, family and model
    numbers (LLVM picks its target, e.g. znver3, from these: a virtual machine may show only
    "AMD EPYC" as the name) and a digest of its vector/FMA instruction-set flags
    (``/proc/cpuinfo``; ``platform.processor()`` elsewhere). XLA generates different code for
    different CPUs, so float32 results recorded on one can differ in their last bits on another."""
    import hashlib
    import platform
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            k, _, v = line.partition(":")
            info.setdefault(k.strip(), v.strip())
    except OSError:
        return platform.processor() or platform.machine()
    flags = sorted(f for f in info.get("flags", "").split() if f.startswith(("avx", "fma", "sse", "amx", "f16c")))
    digest = hashlib.sha1(" ".join(flags).encode()).hexdigest()[:8]
    return (f"{info.get('vendor_id', '?')} {info.get('model name', '?')} "
            f"family {info.get('cpu family', '?')} model {info.get('model', '?')} {digest}")


def recorded_here(recordings: dict):
    """The float bits recorded on this CPU: ``recordings`` maps a :func:`cpu_id` to what a
    test recorded there. On a CPU with no recording the test skips, saying why (XLA's CPU
    code differs between CPUs, so the last bits may move); its behaviour is then checked only
    within one run, by the tests that compare two code paths in the same process."""
    here = cpu_id()
    if here not in recordings:
        pytest.skip(f"float bits recorded on {sorted(recordings)}; this CPU is {here!r}, and XLA's CPU "
                    f"code differs between CPUs, so the last bits may move (the behaviour is checked "
                    f"within one run by this file's other tests)")
    return recordings[here]


def rerun_at_default_xla(request) -> bool:
    """For a test that compares with bits recorded at XLA's default optimisation level: if
    this session compiles at -O0 (:data:`FAST_COMPILE`), run the test again in a fresh pytest
    process at the default level, assert that it passed, and return True (the caller then
    returns). Returns False when the session already runs at the default level."""
    if FAST_COMPILE not in os.environ.get("XLA_FLAGS", ""):
        return False
    env = dict(os.environ, MJXGAIT_TEST_DEFAULT_XLA="1",
               XLA_FLAGS=os.environ["XLA_FLAGS"].replace(FAST_COMPILE, "").strip())
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
                        request.node.nodeid], cwd=REPO, env=env, capture_output=True, text=True)
    assert r.returncode == 0, f"at XLA's default optimisation level:\n{r.stdout[-4000:]}{r.stderr[-2000:]}"
    return True


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs():
    """After each test file, drop jax's in-memory compiled programs (the persistent cache on
    disk keeps them). One worker process compiles thousands of programs over a whole suite;
    three suite runs on a 2-core CPU each had one worker crash with SIGSEGV inside XLA's
    compile or serialisation of a tiny program late in the run (2026-12-24), while the same
    tests passed alone, so the worker no longer keeps every program it ever compiled."""
    yield
    jax.clear_caches()


@pytest.fixture(scope="session")
def gait2d():
    """The planar 18-muscle model, loaded once per test session."""
    from mjxgait.body.model import load_model
    return load_model("gait2d")


# The longest test files first (measured on a 2-core CPU, cold cache): with
# ``-n 2 --dist loadfile`` each worker takes the next file in collection order, so starting
# the long ones first leaves no long file for the end, when the other worker sits idle.
HEAVY_FIRST = ("test_multiprocess.py", "test_shipped_params.py", "test_notebooks.py", "test_smoke_configs.py", "test_refine_defaults.py",
               "test_architectures_in_rollout.py",
               "test_sim.py", "test_cli.py", "test_muscle_rollout.py",
               "test_controller.py", "test_bench_stages.py", "test_robust.py", "test_fidelity.py",
               "test_model.py", "test_sensitivity_cli.py", "test_bench_c.py", "test_bench.py",
               "test_shipped_balance.py", "test_network.py", "test_shipped_gait.py", "test_muscle_opensim.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda it: rank.get(it.path.name, len(rank)))        # stable within a file
