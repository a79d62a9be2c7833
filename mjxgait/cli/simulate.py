"""``python -m mjxgait.simulate CONFIG [--params FILE] [--set key=value ...] [--out DIR]``

Evaluates one parameter set (default: the config's shipped parameters
``sweeps/params/<name>.json``, else the controller defaults) and writes ``summary.json``,
``trajectory.npz``, figures and a video (SPEC public contract); ``--format opensim`` adds
the OpenSim files of :mod:`mjxgait.export`. Progress goes to stderr, the result line to
stdout.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mjxgait.cli.common import add_config_args, check_out_dir, load_params, run_main, setup_jax_env


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjxgait.simulate", description=__doc__.split("\n\n")[1])
    add_config_args(ap, config_required=True)
    ap.add_argument("--params", type=Path, default=None, help="named parameter JSON")
    ap.add_argument("--strict", action="store_true",
                    help="a parameter file that lacks a free parameter is an error (default: a warning)")
    ap.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    ap.add_argument("--no-video", action="store_true", help="skip the video (the slowest output on a CPU)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--format", choices=("mjxgait", "opensim"), default="mjxgait",
                    help="opensim: also write OpenSim .mot/.sto/.xml files (mjxgait.export)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = ap.parse_args(argv)
    setup_jax_env()
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    from mjxgait.core.runinfo import Progress, provenance, r4

    # every check that can fail comes before the first compile
    cfg = load_config(args.config, args.overrides)
    out = args.out or Path("runs") / f"simulate-{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(out, allow_nonempty=args.force, hint="use --force to overwrite it, or another --out")
    ex = build_experiment(cfg)
    if args.params is not None:
        theta, source = load_params(ex.spec, args.params, strict=args.strict), str(args.params)
    else:
        p = ex.shipped_params_path()
        if p.is_file():
            theta, source = load_params(ex.spec, p, strict=args.strict), str(p)
        else:
            theta, source = ex.spec.defaults(free_only=True), "controller defaults"
    say = Progress(args.quiet)
    say(f"{cfg.name}: {cfg.controller.arch} controller, parameters from {source}, "
        f"{cfg.duration_s:g} s -> {out}")
    from mjxgait.output.report import evaluate_one, write_outputs
    t0 = time.perf_counter()
    ev = evaluate_one(ex, theta, say=say)
    summary = write_outputs(ex, ev, out, figures=cfg.output.figures and not args.no_figures,
                            video=cfg.output.video and not args.no_video, say=say,
                            extra={"params_source": source, "wall_s": time.perf_counter() - t0,
                                   **provenance(cfg.seed)})
    if args.format == "opensim":
        from mjxgait.output.export import export_run
        files = export_run(out)
        say(f"OpenSim files: {', '.join(p.name for p in files)}")
    state = "FAILED (non-finite state)" if summary["failed"] else f"fell={summary['fell']}"
    print(f"{cfg.name}: distance {r4(summary['distance_m'])} m, speed {r4(summary['speed_m_s'])} m/s, "
          f"{state}, xcorr {r4(summary['xcorr'])} -> {out}/summary.json")
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
