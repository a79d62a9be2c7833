"""What the command-line runs tell a person while they work: one-line ``[mjxgait]`` progress
messages on stderr (:class:`Progress`), numbers rounded for printing (:func:`r4`), a memory of
how long the last compile of a program took (to say what to expect: :func:`expect_text`,
:func:`remember_seconds`, kept beside the compilation cache) and the CMA-ES progress bar with
those compile lines (:func:`progress_bar`)."""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path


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
    """How long ``key`` (a program's description) took last time [s], if known."""
    try:
        return float(json.loads(_times_file().read_text())[key])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def remember_seconds(key: str, seconds: float) -> None:
    """Store ``seconds`` [s] for ``key`` (best effort; a read-only cache is ignored)."""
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
    """What to expect of compiling ``key``: last time's seconds, or a first-time estimate."""
    s = expected_seconds(key)
    return (f"last time {s:.3g} s; faster when the compilation cache holds it" if s is not None
            else "first time: typically 30-120 s on a CPU; cached afterwards")


def progress_bar(enabled: bool, say: Progress | None = None):
    """The CMA-ES :class:`~mjxgait.search.callbacks.ProgressBar` of the command-line runs:
    tqdm bar and compile lines through ``say`` (default a :class:`Progress`) when ``enabled``,
    with the expected compile time; compile times are remembered either way."""
    from mjxgait.search.callbacks import ProgressBar
    return ProgressBar(enabled, say=say or Progress(quiet=not enabled), expect=expect_text,
                       remember=remember_seconds)
