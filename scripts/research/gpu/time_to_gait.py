"""Time to a human-like gait (issue 26 part 2): the entry point of
:mod:`mjxgait.benchmarks.time_to_gait` (see its docstring; ``--help`` lists the options).

    python scripts/research/gpu/time_to_gait.py human_walk --methods mf,cma --seeds 0 --population 16 \\
        --json time_to_gait.json

Sets the process up as the command-line mains do (persistent compilation cache, the CPU
scheduler fix, headless MuJoCo) before jax is imported, and turns the usual user errors
into one ``error:`` line.
"""
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))     # the checkout, without an install

from mjxgait.cli.common import run_main, setup_jax_env  # noqa: E402

if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "disable")
    setup_jax_env()
    from mjxgait.benchmarks.time_to_gait import main
    sys.exit(run_main(main))
