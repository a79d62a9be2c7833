"""``python -m mjxgait.thesis [--gait CONFIG] [--params FILE] [--out DIR] [--only LIST] [--force]``

Re-runs the thesis's clinical experiments on one harness-free gait (default: the shipped
hybrid CPG + reflex gait ``human_walk_cpg``): standing balance, freezing of gait, the
parkinsonian dose-response against clinical data, and gait initiation. Writes thesis.md
(the thesis's numbers beside ours), thesis.json, figures, and one run folder per single
experiment (as simulate, without video). Progress lines go to stderr.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from mjxgait.cli.common import check_out_dir, run_main, setup_jax_env
from mjxgait.cli.console import make_parser
from mjxgait.output.thesis import EXPERIMENTS, GAIT_DEFAULT      # numpy only: no jax before the checks


def _parser():
    ap = make_parser("thesis", __doc__)
    ap.add_argument("--gait", default=GAIT_DEFAULT,
                    help="the gait config the experiments run over (default human_walk_cpg)")
    ap.add_argument("--params", type=Path, default=None,
                    help="parameter file of the gait (default: sweeps/params/<gait>.json)")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default runs/thesis-<gait>-<time>)")
    ap.add_argument("--only", default=",".join(EXPERIMENTS),
                    help=f"comma-separated experiments to run (default all: {','.join(EXPERIMENTS)})")
    ap.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return ap


def _main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from mjxgait.core.errors import ConfigError
    only = tuple(x.strip() for x in args.only.split(",") if x.strip())
    bad = [x for x in only if x not in EXPERIMENTS]
    if bad or not only:
        raise ConfigError(f"--only: unknown experiment(s) {bad or only}; choose from {', '.join(EXPERIMENTS)}")
    from mjxgait.core.resources import sweeps_dir
    from mjxgait.scenario.config import load_config
    from mjxgait.cli.common import check_params_file, load_params
    # every check before the first compile (those of the command line before jax is
    # imported): the gait and each experiment config load, the parameter file reads for the
    # gait's controller
    gait_cfg = load_config(args.gait)
    for c in ("human_fog", "human_init", "human_parkinson"):
        load_config(c, base=args.gait)
    params = args.params or Path(sweeps_dir()) / "params" / f"{args.gait}.json"
    if not Path(params).is_file():
        raise ConfigError(f"parameter file not found: {params} (give --params)")
    check_params_file(Path(params))
    out = args.out or Path("runs") / f"thesis-{args.gait}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(out, allow_nonempty=args.force, hint="use --force to overwrite it, or another --out",
                  create=False)
    setup_jax_env()
    from mjxgait.cli.progress import Progress
    from mjxgait.cli.provenance import code_version
    from mjxgait.scenario.experiment import build_experiment
    load_params(build_experiment(gait_cfg).spec, Path(params), strict=True)
    out.mkdir(parents=True, exist_ok=True)
    say = Progress(args.quiet)
    say(f"thesis experiments {', '.join(only)} on {args.gait} ({params}) -> {out}")
    from mjxgait.output.thesis import run_thesis
    from mjxgait.output import thesis_report
    t0 = time.perf_counter()
    doc = run_thesis(args.gait, Path(params), out, only, progress=say, code_version=code_version())
    files = thesis_report.write_thesis(doc, out)
    say(f"wrote {', '.join(p.name for p in files)} in {time.perf_counter() - t0:.0f} s")
    print(f"thesis experiments on {args.gait} -> {out / 'thesis.md'}")
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
