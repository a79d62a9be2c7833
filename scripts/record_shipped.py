"""Re-simulate shipped parameter files and write what they claim into each file's
``meta.check`` and ``meta.versions`` (mjxgait.output.shipped). Run it under the locked
versions after a search ships a file, or after regenerating the lock:

    python scripts/record_shipped.py                      # every sweeps/params/*.json
    python scripts/record_shipped.py human_walk human_walk_cpg
    python scripts/record_shipped.py --check              # compare only, write nothing

Recording re-simulates each file plainly and from 10 jittered starts (every start coordinate
moved by up to 1e-6): a band is claimed only when it clears its edge by 2 % of its scale in
all of them, the numbers' tolerances come from the jitter, and a file whose distance or
cadence spreads by more than 5 % prints its defect and exits 1 (it must be re-searched or
retired: mjxgait.output.shipped).

A file whose config is not its name names it once: --config human_walk_robust=human_walk.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    from mjxgait.cli.common import setup_jax_env
    setup_jax_env()
    from mjxgait.core.resources import sweeps_dir
    from mjxgait.output import shipped
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="parameter file stems (default: all)")
    ap.add_argument("--check", action="store_true", help="compare with the recorded block only")
    ap.add_argument("--config", action="append", default=[], metavar="FILE=CONFIG",
                    help="the config of a file whose config is not its name")
    args = ap.parse_args(argv)
    pdir = Path(sweeps_dir()) / "params"
    paths = [pdir / f"{n}.json" for n in args.names] or sorted(pdir.glob("*.json"))
    cfg_of = dict(s.split("=", 1) for s in args.config)
    rc = 0
    experiments = {}                     # one Experiment (one compiled rollout) per config
    for p in paths:
        cfg = cfg_of.get(p.stem) or shipped.check_config_name(p)
        ex = experiments.setdefault(cfg, shipped.experiment(cfg))
        if args.check:
            rec = json.loads(p.read_text())["meta"]["check"]
            bad = shipped.compare(rec, shipped.measure(p, ex=ex))
            print(f"{p.stem}: {'ok' if not bad else '; '.join(bad)}", flush=True)
            rc |= bool(bad)
        else:
            b = shipped.record(p, ex=ex)
            near = f" ({len(b['bands_near_edge'])} near an edge, not claimed)" if b["bands_near_edge"] else ""
            print(f"{p.stem}: {b['config']} {b['duration_s']:g} s, fell={b['fell']}, "
                  f"{b['distance_m']} m, cadence {b['cadence_steps_min']}, stance {b['stance_fraction']}, "
                  f"foot load {b['foot_load_bw']}, claims {len(b['bands_pass'])}/{b['bands_total']} bands"
                  f"{near}; jitter spread {b['jitter']['spread']}", flush=True)
            for d in b["defects"]:
                print(f"error: {p.stem}: not one gait under start jitter: {d}", file=sys.stderr, flush=True)
            rc |= bool(b["defects"])
    return rc


if __name__ == "__main__":
    sys.exit(main())
