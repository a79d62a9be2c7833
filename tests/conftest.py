"""Shared pytest setup: CPU-friendly XLA flags and a persistent compilation cache (set
before jax is imported), and a session-scoped ``gait2d`` model fixture."""
from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_flag = "--xla_cpu_enable_concurrency_optimized_scheduler=false"   # avoids CPU deadlocks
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


@pytest.fixture(scope="session")
def gait2d():
    """The planar 18-muscle model, loaded once per test session."""
    from mjxgait.body.model import load_model
    return load_model("gait2d")


# The longest test files first (measured on a 2-core CPU, cold cache): with
# ``-n 2 --dist loadfile`` each worker takes the next file in collection order, so starting
# the long ones first leaves no long file for the end, when the other worker sits idle.
HEAVY_FIRST = ("test_notebooks.py", "test_refine_defaults.py", "test_architectures_in_rollout.py",
               "test_sim.py", "test_cli.py", "test_shipped_params.py", "test_muscle_rollout.py",
               "test_controller.py", "test_bench_stages.py", "test_robust.py", "test_fidelity.py",
               "test_model.py", "test_sensitivity_cli.py", "test_bench_c.py", "test_bench.py",
               "test_shipped_balance.py", "test_network.py", "test_shipped_gait.py", "test_muscle_opensim.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda it: rank.get(it.path.name, len(rank)))        # stable within a file
