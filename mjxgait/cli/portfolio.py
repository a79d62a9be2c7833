"""python -m mjxgait.portfolio [CONFIG] [--set key=value ...] [--out DIR] [--resume DIR] [--budget-s S]

Searches with a portfolio: optimizer.islands independent CMA-ES islands (each its own seed,
start and objective: optimizer.island_overrides), every candidate scored under the nominal
run and the scenarios.extra scenarios, all in one batched rollout per generation. An
island's best is the best proposal that kept its score when re-simulated outside the search
batch. --budget-s ends the call before the generation that would pass it (a GPU call's
limit); --resume DIR continues exactly from DIR/portfolio.npz, on any device. Writes
config.toml, portfolio.npz, history.csv, islands.csv, best_params.json and summary.json
(the Python API: mjxgait.run_portfolio). --export K FILE writes island K's best of a run
(--out DIR or --resume DIR) as a parameter file for simulate --params. --processes N runs it
as N joined processes on this host, the islands split over all their devices (across hosts:
the JAX_* environment; docs/distributed.md).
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
    ap = make_parser("portfolio", __doc__)
    add_config_args(ap, config_required=False)
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the portfolio in DIR (its config.toml and portfolio.npz)")
    ap.add_argument("--budget-s", type=float, default=None, metavar="S",
                    help="end this call before the generation that would pass S seconds")
    ap.add_argument("--export", nargs=2, default=None, metavar=("K", "FILE"),
                    help="write island K's verified best of the run in --out/--resume DIR to FILE and exit")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    add_process_args(ap)
    return ap


def _main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if list_or_require_config(ap, args):
        return 0
    from mjxgait.scenario.config import ConfigError, load_config
    if args.budget_s is not None and not args.budget_s > 0:
        raise ConfigError(f"--budget-s must be > 0, got {args.budget_s}")
    if args.export is not None:
        run = args.resume or args.out
        if run is None or not (run / "best_params.json").is_file():
            raise ConfigError("--export needs --out DIR (or --resume DIR) of a portfolio run with best_params.json")
        try:
            k = int(args.export[0])
        except ValueError:
            raise ConfigError(f"--export K: K must be an island number, got {args.export[0]!r}") from None
        dest = Path(args.export[1])
        if dest.exists():
            raise ConfigError(f"--export: {dest} exists; choose another file")
        setup_jax_env()
        from mjxgait.cli.api.portfolio import export_island
        print(f"[mjxgait] island {k} -> {export_island(run, k, dest)}")
        return 0
    if args.resume is not None:
        out = args.resume
        if not (out / "config.toml").is_file() or not (out / "portfolio.npz").is_file():
            raise ConfigError(f"--resume {out}: no config.toml/portfolio.npz there")
        if args.config is not None:
            raise ConfigError("--resume takes its config from the run folder; drop CONFIG")
        cfg = load_config(out / "config.toml", args.overrides)
    else:
        cfg = load_config(args.config, args.overrides)
        out = args.out or Path("runs") / f"{cfg.name}-portfolio-{time.strftime('%Y%m%d-%H%M%S')}"
        if (out / "portfolio.npz").exists():
            raise ConfigError(f"{out} already holds a portfolio; use --resume {out} or another --out")
        check_out_dir(out, create=False)
    if args.processes is not None and args.processes < 1:
        raise ConfigError(f"--processes must be >= 1, got {args.processes}")
    if args.processes and args.processes > 1 and "JAX_PROCESS_ID" not in os.environ:
        return launch_local("mjxgait.portfolio", local_argv(sys.argv[1:] if argv is None else list(argv), out),
                            args.processes, out)
    setup_jax_env()
    join(args, ap)
    from mjxgait.cli.api.portfolio import run_portfolio
    from mjxgait.cli.progress import Progress
    r = run_portfolio(cfg, out, resume=args.resume is not None, budget_s=args.budget_s,
                      progress=not args.quiet, say=Progress(args.quiet))
    if args.quiet:
        return 0
    s, c = r.summary, r.summary["calls"][-1]
    rate = c.get("sim_s_per_s")
    print(f"[mjxgait] {s['generations']} generations ({s['stop_reason']}), this call {c['generations']} in "
          f"{c['wall_s']:.0f} s on {c['device']}"
          f"{f', {rate:.0f} sim-s/s' if rate else ''}; best island {s['best_island']}: {s['best_score']} "
          f"(reproduced {s['reproduced_bests']}/{s['proposed_bests']} proposals) -> {out / 'summary.json'}")
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
