"""``python -m mjxgait.export RUN_DIR [--out DIR] [--model NAME|PATH] [--force]``

Writes the OpenSim files of a run folder (a simulate run, or a sweep's best/): kinematics.mot,
grf.mot, excitations.sto, activations.sto and grf.xml (mjxgait.output.export.export_run), into
RUN_DIR or --out, with the model the run used (the "model" its summary.json records). Refuses
to overwrite files already there unless --force.
"""
from __future__ import annotations

import sys
from pathlib import Path

from mjxgait.cli.console import make_parser

#: The files :func:`mjxgait.output.export.export_run` writes (a test keeps the two equal).
EXPORT_FILES = ("kinematics.mot", "grf.mot", "excitations.sto", "activations.sto", "grf.xml")


def _parser():
    ap = make_parser("export", __doc__)
    ap.add_argument("run_dir", type=Path, help="a run folder holding trajectory.npz")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: RUN_DIR)")
    ap.add_argument("--model", default=None,
                    help="model name or XML path (default: the model the run's summary.json records; "
                         "another one is used with a warning; a run that records none: gait2d, with a warning)")
    ap.add_argument("--force", action="store_true", help="overwrite OpenSim files already in the output folder")
    return ap


def _main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from mjxgait.cli.common import check_out_dir
    from mjxgait.core.errors import ConfigError
    traj = args.run_dir / "trajectory.npz"
    if not traj.is_file():
        raise ConfigError(f"{traj} not found (a simulate run folder, or a sweep's best/)")
    out = args.out if args.out is not None else args.run_dir
    check_out_dir(out, allow_nonempty=True, create=False)
    there = [n for n in EXPORT_FILES if (out / n).exists()]
    if there and not args.force:
        raise ConfigError(f"{out} already holds {', '.join(there)}; use --force to overwrite them, "
                          f"or another --out")
    from mjxgait.output.export import export_run      # mujoco: after the checks
    for p in export_run(args.run_dir, out, model=args.model):
        print(p)
    return 0


def main(argv=None) -> int:
    from mjxgait.cli.common import run_main
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
