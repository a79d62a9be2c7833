"""``python -m mjxgait.simulate CONFIG [--params FILE] [--set key=value ...] [--out DIR]``

Evaluates one parameter set (default: the config's shipped parameters
``sweeps/params/<name>.json``, else the controller defaults) and writes ``summary.json``,
``trajectory.npz``, figures and a video (SPEC public contract).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .cli import add_config_args, run_main, setup_jax_env


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjxgait.simulate", description=__doc__.split("\n\n")[1])
    add_config_args(ap, config_required=True)
    ap.add_argument("--params", type=Path, default=None, help="named parameter JSON")
    ap.add_argument("--no-video", action="store_true")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    setup_jax_env()
    from .config import load_config
    from .experiment import build_experiment
    from .report import evaluate_one, write_outputs

    cfg = load_config(args.config, args.overrides)
    ex = build_experiment(cfg)
    if args.params is not None:
        theta, source = ex.spec.load(args.params), str(args.params)
    else:
        p = ex.shipped_params_path()
        theta, source = ex.initial_theta(), (str(p) if p.is_file() else "controller defaults")
    out = args.out or Path("runs") / f"simulate-{cfg['name']}-{time.strftime('%Y%m%d-%H%M%S')}"
    t0 = time.perf_counter()
    ev = evaluate_one(ex, theta)
    summary = write_outputs(ex, ev, out, figures=cfg["output"]["figures"] and not args.no_figures,
                            video=cfg["output"]["video"] and not args.no_video,
                            extra={"params_source": source, "wall_s": time.perf_counter() - t0})
    state = "FAILED (non-finite state)" if summary["failed"] else f"fell={summary['fell']}"
    print(f"{cfg['name']}: distance {summary['distance_m']} m, speed {summary['speed_m_s']} m/s, "
          f"{state}, xcorr {summary['xcorr']} -> {out}/summary.json")
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
