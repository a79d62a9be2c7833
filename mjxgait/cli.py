"""Shared command-line plumbing: config arguments and clear error exits."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def setup_jax_env() -> None:
    """Persistent compilation cache and the CPU scheduler fix (SPEC: MJX facts), set before
    jax is imported by the commands."""
    flag = "--xla_cpu_enable_concurrency_optimized_scheduler=false"   # large CPU batches deadlock without it
    if flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flag).strip()
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path.home() / ".cache" / "mjxgait" / "jax"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")


def add_config_args(ap: argparse.ArgumentParser, config_required: bool) -> None:
    ap.add_argument("config", nargs=None if config_required else "?", default=None,
                    help="config name in sweeps/ or path to a TOML file"
                         + ("" if config_required else " (default: the embedded default)"))
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config key, e.g. --set optimizer.population=64 (repeatable)")
    ap.add_argument("--out", type=Path, default=None, help="output folder")


def run_main(fn, argv=None) -> int:
    """Run ``fn(argv)``; turn the expected user errors into one clear line and exit 2."""
    from .config import ConfigError
    from .params import ParamError
    try:
        return fn(argv) or 0
    except (ConfigError, ParamError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (a sweep can be continued with --resume DIR)", file=sys.stderr)
        return 130
