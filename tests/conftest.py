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


@pytest.fixture(scope="session")
def gait2d():
    """The planar 18-muscle model, loaded once per test session."""
    from mjxgait.body.model import load_model
    return load_model("gait2d")
