"""``python -m mjxgait.sensitivity CONFIG [--params FILE] [--set key=value ...] [--out DIR] [--seeds N] [--estimator auto|fwd|es] ...``

Sensitivity map of one parameter set (default: the config's shipped parameters
``sweeps/params/<name>.json``, else the controller defaults, as ``simulate``): the
derivative of each smooth gait measure (:mod:`mjxgait.analysis.smooth_measures`) w.r.t.
each free controller parameter, with an error bar over seeds, in parameter units and
normalised by the parameter's range. Writes ``sensitivity.json``, the heat map
``sensitivity.png`` and the ten most influential parameters per measure (``top10.md``,
also in the JSON). Progress goes to stderr, a summary to stdout. The same from Python:
``mjxgait.run_sensitivity`` (:mod:`mjxgait.cli.api.sensitivity`).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from mjxgait.cli.common import (add_config_args, check_out_dir, check_params_file, list_or_require_config,
                                run_main, setup_jax_env)
from mjxgait.cli.console import make_parser

def _parser():
    ap = make_parser("sensitivity", __doc__)
    add_config_args(ap, config_required=True)
    ap.add_argument("--params", type=Path, default=None, help="named parameter JSON (the point)")
    ap.add_argument("--strict", action="store_true", help="a parameter file lacking a free parameter is an error")
    ap.add_argument("--estimator", choices=("auto", "fwd", "es"), default="auto",
                    help="fwd: forward mode (jvp) with Gaussian smoothing; es: antithetic ES "
                         "(zeroth order); auto: es when the nominal rollout touches the ground or a "
                         "joint limit, else fwd (fwd too when only rhythm_hz is asked for)")
    ap.add_argument("--seeds", type=int, default=4, help="independent estimates per derivative (>= 2; error bar)")
    ap.add_argument("--sigma", type=float, default=None,
                    help="smoothing width, fraction of each parameter's range (default fwd 0.005, es 0.02)")
    ap.add_argument("--pairs", type=int, default=16, help="es: antithetic pairs per seed")
    ap.add_argument("--wrt", action="append", default=[], metavar="PATTERN",
                    help="differentiate only w.r.t. these free parameters (name or glob, e.g. "
                         "'hip1.*', comma lists; repeatable; default all)")
    ap.add_argument("--measures", default=None, help="comma list of measures (default all)")
    ap.add_argument("--fd-check", action="append", default=[], metavar="PATTERN",
                    help="also central finite differences of the same simulator for these parameters")
    ap.add_argument("--fd-step", type=float, default=0.004, help="finite-difference step, fraction of the range")
    ap.add_argument("--top", type=int, default=10, help="parameters listed per measure")
    ap.add_argument("--batch", type=int, default=32, help="rollouts (es) or jvps (fwd) per compiled call")
    ap.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    ap.add_argument("--no-figures", action="store_true", help="skip the heat map sensitivity.png")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return ap


def _main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if list_or_require_config(ap, args):
        return 0
    from mjxgait.scenario.config import load_config

    # every check that can fail comes before the first compile, those of the command line
    # before jax is imported; the output folder is made only when there is a result
    from mjxgait.cli.api.sensitivity import check_settings
    check_settings(estimator=args.estimator, seeds=args.seeds, pairs=args.pairs, batch=args.batch,
                   sigma=args.sigma, fd_step=args.fd_step, top=args.top)
    cfg = load_config(args.config, args.overrides)
    check_params_file(args.params)
    out = args.out or Path("runs") / f"sensitivity-{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(out, allow_nonempty=args.force, hint="use --force to overwrite it, or another --out",
                  create=False)
    setup_jax_env()
    from mjxgait.cli.api.sensitivity import run_sensitivity
    from mjxgait.cli.progress import Progress, r4
    r = run_sensitivity(cfg, out, params=args.params, strict=args.strict, measures=args.measures, wrt=args.wrt,
                        fd_check=args.fd_check, estimator=args.estimator, seeds=args.seeds, pairs=args.pairs,
                        batch=args.batch, sigma=args.sigma, fd_step=args.fd_step, top=args.top,
                        figures=not args.no_figures, say=Progress(args.quiet))
    doc = r.doc
    for n in doc["notes"]:
        print(f"warning: {n}", file=sys.stderr)
    print(f"{cfg.name}: {r.estimator} sensitivities of {len(doc['measures'])} measures to {len(r.wrt)} parameters "
          f"({args.seeds} seeds, {r4(doc['wall_s'])} s) -> {out}/sensitivity.json")
    for m in (d["name"] for d in doc["measures"]):
        t = doc["top"][m][0]
        print(f"  {m}: top {t['param']} {_num(t['normalized'])} +- {_num(t['normalized_se'])} per range")
    return 0


def _num(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
