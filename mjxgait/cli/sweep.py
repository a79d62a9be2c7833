"""``python -m mjxgait.sweep [CONFIG] [--set key=value ...] [--out DIR] [--resume DIR] [--processes N]``

Searches controller parameters with CMA-ES (evosax) on the batched MJX rollout, optionally
refines the best by gradient ascent (optax), and writes to its run folder: the resolved
``config.toml``, ``history.csv`` (one row per generation), ``checkpoint.npz`` (for
--resume), ``best_params.json`` (the best parameters by name), ``summary.json`` (the best
score and the verdict on its gait, generations, population size, wall time, simulated
seconds, the path of best_params.json, versions), ``score_history.png``, the best gait's
``best/`` folder (summary, trajectory, figures, video) and ``population.npz``: the last
evaluated generation, one row per candidate: ``theta`` (its free parameters, one column
each, named in ``names``), its ``fitness`` in the search (NaN where the rollout failed,
marked in ``failed``), every objective term as ``term.<name>``, and the ``generation`` and
``restart`` counters. With no CONFIG it runs the embedded default (a small sweep that
finishes in minutes on a laptop CPU). The same from Python: ``mjxgait.run_sweep``
(:mod:`mjxgait.cli.api.sweep`). ``--processes N`` runs it as N joined processes on this host,
the population split over all their devices (across hosts: the ``JAX_*`` environment;
:mod:`mjxgait.cli.launch`, docs/distributed.md).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from mjxgait.cli.common import add_config_args, check_out_dir, list_or_require_config, run_main, setup_jax_env
from mjxgait.cli.console import make_parser
from mjxgait.cli.launch import add_process_args, join, launch_local, local_argv


def _parser():
    ap = make_parser("sweep", __doc__)
    add_config_args(ap, config_required=False)
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue a killed run from DIR/checkpoint.npz (uses DIR/config.toml)")
    ap.add_argument("--no-video", action="store_true", help="skip the best gait's video (slow on a CPU)")
    ap.add_argument("--force", action="store_true", help="start a new run in a non-empty --out folder "
                    "that holds no run (a folder with checkpoint.npz is never overwritten)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    ap.add_argument("--devices", type=int, default=None, metavar="N",
                    help="shard each generation's population over N local devices (0 = all; "
                         "overrides optimizer.devices; the population must be a multiple of N; "
                         "a resume may change it). On CPU, virtual devices need XLA_FLAGS="
                         "--xla_force_host_platform_device_count=N")
    add_process_args(ap)
    return ap


def _main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if list_or_require_config(ap, args):
        return 0
    if args.devices is not None:
        args.overrides = list(args.overrides) + [f"optimizer.devices={args.devices}"]
    from mjxgait.scenario.config import ConfigError, load_config

    # the command line's checks first, before jax is imported; the run folder is made only
    # once every check passed (by mjxgait.run_sweep, which does the run)
    if args.resume is not None:
        out = args.resume
        if not (out / "config.toml").is_file() or not (out / "checkpoint.npz").is_file():
            raise ConfigError(f"--resume {out}: no config.toml/checkpoint.npz there")
        if args.config is not None:
            raise ConfigError("--resume takes its config from the run folder; drop CONFIG")
        cfg = load_config(out / "config.toml", args.overrides)
        check_out_dir(out, allow_nonempty=True)
    else:
        cfg = load_config(args.config, args.overrides)
        out = args.out or Path("runs") / f"{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        if (out / "checkpoint.npz").exists():
            raise ConfigError(f"{out} already holds a run; use --resume {out} or another --out")
        check_out_dir(out, allow_nonempty=args.force, hint="use --force to start a run there, or another --out",
                      create=False)
    if args.processes is not None and args.processes < 1:
        raise ConfigError(f"--processes must be >= 1, got {args.processes}")
    if args.processes and args.processes > 1 and "JAX_PROCESS_ID" not in os.environ:
        return launch_local("mjxgait.sweep", local_argv(sys.argv[1:] if argv is None else list(argv), out),
                            args.processes, out)
    setup_jax_env()
    join(args, ap)
    from mjxgait.cli.api.sweep import run_sweep
    from mjxgait.cli.progress import Progress, r4
    resume = args.resume is not None
    r = run_sweep(cfg, out, resume=resume, progress=not args.quiet, video=not args.no_video,
                  say=Progress(args.quiet))
    if not args.quiet:
        s, g = r.summary, r.summary["best_gait"]
        print(f"[mjxgait] best score {r4(s['best_score'])} after {s['generations']} generations "
              f"({s['wall_s']:.0f} s): distance {r4(g['distance_m'])} m, fell={g['fell']}, "
              f"xcorr {r4(g['xcorr'])} -> {out / 'summary.json'}")
        print(f"[mjxgait] {s['best_score_note']}")
        print(f"[mjxgait] verdict on the best: {s['verdict']}")
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
