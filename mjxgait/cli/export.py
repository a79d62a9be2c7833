"""``python -m mjxgait.export RUN_DIR [--out DIR] [--model NAME|PATH]``: the OpenSim files of a run
(:func:`mjxgait.output.export.export_run`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjxgait.output.export import export_run


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjxgait.export", description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path, help="a run folder holding trajectory.npz")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: RUN_DIR)")
    ap.add_argument("--model", default="gait2d", help="model name or XML path the run used")
    args = ap.parse_args(argv)
    from mjxgait.cli.common import check_out_dir
    if args.out is not None:
        check_out_dir(args.out, allow_nonempty=True)
    for p in export_run(args.run_dir, args.out, model=args.model):
        print(p)
    return 0


def main(argv=None) -> int:
    from mjxgait.cli.common import run_main
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
