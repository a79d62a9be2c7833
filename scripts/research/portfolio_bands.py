"""Time to gait of a portfolio (issue 33, item 7): every island's verified best of a run
folder (``python -m mjxgait.portfolio``'s ``best_params.json``) re-simulated on this machine
the way ``python -m mjxgait.simulate`` does (one candidate alone, the config's own harness
setting, ``--duration`` seconds, default 20), with its acceptance bands and the call it was
found in.

    python scripts/research/portfolio_bands.py RUN_DIR [--duration 20] [--islands 0,3,5]
        [--config NAME] [--json OUT.json]

``--config``: the config to re-simulate under (default the run's own config, with
``duration_s`` set and no scenarios). Prints one line per island (label, score, speed,
bands passed, the failing ones) and writes the JSON table: per island ``label``,
``generation`` found, ``wall_minutes`` (the run's wall time up to that generation, all
calls, from history.csv; on the device of each call in summary.json), ``verdict``, ``bands_passed``, ``bands_total``, ``failing``, ``speed_m_s``, ``fell``.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np



def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--islands", default="")
    ap.add_argument("--config", default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--starts", action="store_true",
                    help="also re-simulate each distinct start mean (generation 0) of the islands")
    a = ap.parse_args(argv)
    from mjxgait.cli.common import setup_jax_env
    setup_jax_env()
    from mjxgait.output.report import band_results, clean_json, evaluate_one, named_bands, verdict
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment

    summary = json.loads((a.run / "summary.json").read_text())
    best = json.loads((a.run / "best_params.json").read_text())["islands"]
    cfg = load_config(a.config or (a.run / "config.toml"), [f"duration_s={a.duration}", "scenarios.extra=[]"])
    ex = build_experiment(cfg)
    calls = summary["calls"]
    wall = {}                                        # generation -> cumulative wall minutes (history.csv)
    with open(a.run / "history.csv") as f:
        for r in csv.DictReader(f):
            wall[int(r["generation"])] = float(r["wall_s"]) / 60
    which = [int(x) for x in a.islands.split(",") if x] or range(len(best))
    jobs = []
    if a.starts:
        with np.load(a.run / "portfolio.npz") as f:
            means = json.loads(str(f["meta"]))["base_means"]
        seen = {}
        for k, m in enumerate(means):
            seen.setdefault(tuple(m), k)
        for m, k in seen.items():
            jobs.append((k, f"start of {best[k]['label']}", None, 0, np.asarray(m, np.float32)))
    for k in which:
        b = best[k]
        if b["params"] is not None:
            jobs.append((k, b["label"], b["score"], summary["islands_result"][k]["best_generation"],
                         ex.spec.from_dict(b["params"], allow_missing=False)))
    rows = []
    for k, label, score, gen, theta in jobs:
        ev = evaluate_one(ex, theta)
        g = dict(ev["gait_summary"])
        bands = band_results(named_bands(g["acceptance"]))
        m = ev["res"].metrics
        s = dict(duration_s=float(m.duration_s), distance_m=float(m.distance_m), fell=bool(m.fell),
                 failed=bool(m.failed), fall_time_s=float(m.fall_time_s),
                 speed_m_s=float(m.distance_m) / float(m.duration_s), bands=bands)
        row = dict(island=k, label=label, score=score, generation=gen, wall_minutes=wall.get(gen, 0.0),
                   verdict=verdict(s), bands_passed=len(bands["pass"]),
                   bands_total=sum(len(v) for v in bands.values()), failing=bands["fail"],
                   not_measurable=bands["not_measurable"], speed_m_s=s["speed_m_s"], fell=s["fell"],
                   fall_time_s=s["fall_time_s"])
        rows.append(row)
        print(f"island {k} {label}: score {score}, generation {gen} ({row['wall_minutes']:.2f} min): "
              f"{row['verdict']}", flush=True)
    out = dict(run=str(a.run), config=cfg.name, duration_s=a.duration, device="cpu (this machine)",
               calls=[{k: c[k] for k in ("device", "generations", "wall_s")} for c in calls], islands=rows)
    if a.json is not None:
        a.json.write_text(json.dumps(clean_json(out), indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
