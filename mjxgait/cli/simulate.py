"""``python -m mjxgait.simulate CONFIG [--params FILE] [--set key=value ...] [--out DIR]``

Evaluates one parameter set (default: the config's shipped parameters
sweeps/params/<name>.json, else the controller defaults) and writes summary.json,
trajectory.npz, figures and a video; --format opensim adds the OpenSim files of
python -m mjxgait.export. Progress goes to stderr; the result line and the verdict (walks or
falls, how many acceptance bands pass) to stdout. --list lists the configs. The same from
Python: ``mjxgait.run_simulation`` (:mod:`mjxgait.cli.api.simulation`).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from mjxgait.cli.common import (add_config_args, check_out_dir, check_params_file, list_or_require_config,
                                run_main, setup_jax_env)
from mjxgait.cli.console import make_parser


def _parser():
    ap = make_parser("simulate", __doc__)
    add_config_args(ap, config_required=True)
    ap.add_argument("--params", type=Path, default=None,
                    help="named parameter JSON (default: the config's shipped file, else the controller defaults)")
    ap.add_argument("--strict", action="store_true",
                    help="a parameter file that lacks a free parameter is an error (default: a warning)")
    ap.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    ap.add_argument("--no-video", action="store_true", help="skip the video (the slowest output on a CPU)")
    ap.add_argument("--no-figures", action="store_true", help="skip the figures")
    ap.add_argument("--format", choices=("mjxgait", "opensim"), default="mjxgait",
                    help="opensim: also write OpenSim .mot/.sto/.xml files (mjxgait.export)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return ap


def _main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if list_or_require_config(ap, args):
        return 0
    from mjxgait.scenario.config import load_config

    # every check that can fail comes before the first compile; those on the command line
    # before jax and mujoco are imported, and nothing is created until the run has a result
    cfg = load_config(args.config, args.overrides)
    check_params_file(args.params)
    out = args.out or Path("runs") / f"simulate-{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(out, allow_nonempty=args.force, hint="use --force to overwrite it, or another --out",
                  create=False)
    setup_jax_env()
    from mjxgait.cli.api.simulation import run_simulation
    from mjxgait.cli.progress import Progress, r4
    r = run_simulation(cfg, out, params=args.params, strict=args.strict, progress=not args.quiet,
                       figures=not args.no_figures, video=not args.no_video, format=args.format,
                       say=Progress(args.quiet))
    summary = r.summary
    state = "FAILED (non-finite state)" if summary["failed"] else f"fell={summary['fell']}"
    print(f"{cfg.name}: distance {r4(summary['distance_m'])} m, speed {r4(summary['speed_m_s'])} m/s, "
          f"{state}, xcorr {r4(summary['xcorr'])} -> {out}/summary.json")
    if summary.get("scone"):                        # SCONE's objective (sim.scone_measure)
        sc = summary["scone"]
        pub = "" if sc.get("scone_published") is None else (
            f" (SCONE's value for the case's published 2846_0.518_0.517.par: {sc['scone_published']:g},"
            f" its generation's best; {sc['scone_published_median']:g} is the median)")
        print(f"SCONE objective {sc['total']:.4g} = gait {sc['gait.weighted']:.4g} + effort {sc['effort.weighted']:.4g}"
              f" + dof limits {sc['dof_limits']:.4g}{pub}")
    print(f"verdict: {summary['verdict']}")          # the last line: what the run did
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
