"""Thesis §5.3.1: graded "parkinsonian" variants of the muscle8 walk and their gait table.

    python scripts/research/parkinson_table.py [--runs runs/parkinson] [--reuse]
        [--md docs/results/parkinson_table.md] [--json docs/results/parkinson_table.json]

The thesis (§5.3.1) says only that the parameters of each CPG "can be varied independently"
to get "slow, narrow steps observed in parkinsonian patients"; it prints no parameters or
numbers for that gait. Here the normal walk is ``muscle8_walk`` with the parameters of
``--params`` (default the shipped ``sweeps/retired/muscle8_walk.json``, the H100 gait, which
barely responds: docs/results/parkinson_table.md; the H200 gait ``muscle8_walk_h200.json``
does: docs/results/parkinson_table_h200.md), and every variant is the *same* parameter set under a
weaker descending (MLR) drive, set through the config (``sweeps/muscle8_parkinson.toml``)
and ``--set`` overrides: the PF threshold theta_MLR is raised (the thesis's start/stop
signal, §5.3.3: 5 freezes the gait, a smaller value is a partial clamp of every CPG's
pattern formation), graded 0.5 / 1.5 / 2.0. ``--dose`` adds theta_MLR alone over
0.25-2.5 and the PF gain alpha_MLR (the thesis's stride-length signal, §5.3) alone over
0.4-0.85. Each variant is one ``python -m mjxgait.simulate`` run of 10 s (commands in the
JSON); the table is computed from its ``summary.json`` and ``trajectory.npz``.

Methods per column (gait events are NOT used: the feet chatter, see docs/gallery.md):
  distance   pelvis x at the end (or at a fall) minus the start (summary ``distance_m``)
  speed      pelvis x gained from ``SKIP_S`` to the end / that time (steady walking)
  f_hip      largest FFT peak of the right hip angle after ``SKIP_S`` within 0.6-1.4 x
             the CPG frequency (Hann FFT, ``mjxgait.analysis.rhythm.dominant_frequency``): the
             stride (gait-cycle) frequency; f_hip_peak_hz: the same without the band
  period     1 / f_hip; cadence = 2 steps per stride x 60 x f_hip [steps/min]
  stride     speed x period; step = stride / 2 (legs in anti-phase)
  CPG        RG frequency (summary ``cpg_frequency_hz``, FFT of the first half-centre)
  hip range  right hip angle max - min after ``SKIP_S`` [deg]
  excitation mean muscle excitation (18 muscles) after ``SKIP_S``
  stalled    share of the time after ``SKIP_S`` with a 1-s mean speed < ``STALL_M_S``
Our model is planar (2-D sagittal): step *width* cannot be represented at all, so the
"narrow steps" of the thesis are read as short steps.
"""
from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from mjxgait.analysis.rhythm import dominant_frequency  # noqa: E402
from mjxgait.output.report import clean_json  # noqa: E402
PARAMS = "sweeps/retired/muscle8_walk.json"
SKIP_S = 2.0
STALL_M_S = 0.2       # a 1-s mean pelvis speed below this counts as stalled

#: (name, config, --set overrides, description). An override of mlr.schedules replaces the
#: whole table (config.py semantics), so each variant names every signal it changes.
VARIANTS = [
    ("normal", "muscle8_walk", [], "none (α_MLR 1, θ_MLR 0)"),
    ("pd_mild", "muscle8_parkinson", ["mlr.schedules={theta_mlr = 0.5}"], "θ_MLR 0.5"),
    ("pd_moderate", "muscle8_parkinson", [], "θ_MLR 1.5 (the config as shipped)"),
    ("pd_severe", "muscle8_parkinson", ["mlr.schedules={theta_mlr = 2.0}"], "θ_MLR 2.0"),
]
#: --dose: the response to each MLR signal alone (theta_MLR at alpha 1, alpha_MLR at theta 0)
DOSE = ([(f"theta_{v:g}", "muscle8_parkinson", [f"mlr.schedules={{theta_mlr = {v}}}"], f"θ_MLR {v:g}")
         for v in (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5)]
        + [(f"alpha_{v:g}", "muscle8_parkinson", [f"mlr.schedules={{alpha_mlr = {v}}}"], f"α_MLR {v:g}")
           for v in (0.4, 0.55, 0.7, 0.85)])


def command(name, config, overrides, runs: Path) -> list[str]:
    cmd = [sys.executable, "-m", "mjxgait.simulate", config, "--params", PARAMS, "--no-video",
           "--out", str(runs / name)]
    for o in overrides:
        cmd += ["--set", o]
    return cmd


def metrics(run: Path) -> dict:
    s = json.loads((run / "summary.json").read_text())
    z = np.load(run / "trajectory.npz")
    t, alive = z["t"], z["alive"].astype(bool)
    dt = float(t[1] - t[0])
    sel = (t > SKIP_S) & alive
    hip = z["joint_angles"][:, 0]
    px = z["pelvis_x"]
    i = np.nonzero(sel)[0]
    speed = float((px[i[-1]] - px[i[0]]) / (t[i[-1]] - t[i[0]])) if len(i) > 1 else float("nan")
    f_cpg = s["cpg_frequency_hz"]
    f_peak = dominant_frequency(hip[sel], dt)                  # largest hip-angle peak
    # the stride (fundamental) frequency: the hip peak near the CPG rhythm; a degenerate gait
    # can put the largest peak at a harmonic (2 f_CPG) or below the rhythm, see f_hip_peak_hz
    f_hip = dominant_frequency(hip[sel], dt, band=(0.6 * f_cpg, 1.4 * f_cpg)) if f_cpg else f_peak
    period = 1.0 / f_hip
    names = [str(n) for n in z["muscle_names"]]
    w = int(round(1.0 / dt))                                   # trailing 1-s moving average
    ma = np.convolve(z["pelvis_vx"], np.ones(w) / w, mode="valid")
    ma = ma[(t[w - 1:] > SKIP_S) & alive[w - 1:]]
    return dict(
        distance_m=s["distance_m"], speed_m_s=speed, f_hip_hz=f_hip, f_hip_peak_hz=f_peak,
        stride_period_s=period,
        cadence_steps_min=120.0 * f_hip, stride_length_m=speed * period,
        step_length_m=0.5 * speed * period, cpg_frequency_hz=s["cpg_frequency_hz"],
        hip_range_deg=float(np.degrees(np.ptp(hip[sel]))),
        knee_range_deg=float(np.degrees(np.ptp(z["joint_angles"][sel, 1]))),
        mean_excitation=float(z["excitation"][sel].mean()),
        stalled_fraction=float(np.mean(ma < STALL_M_S)) if len(ma) else float("nan"),
        speed_1s_min_m_s=float(ma.min()) if len(ma) else float("nan"),
        speed_1s_max_m_s=float(ma.max()) if len(ma) else float("nan"),
        mean_excitation_per_muscle={n: float(v) for n, v in zip(names, z["excitation"][sel].mean(0))},
        fell=s["fell"], fall_time_s=s["fall_time_s"], xcorr=s["xcorr"],
        events_unreliable=dict(period_s=s["period_s"], stride_length_m=s["stride_length_m"],
                               cadence_steps_min=s["cadence_steps_min"], n_strides=s["n_strides"]))


def _rel(arg: str) -> str:
    p = Path(arg)
    return str(p.relative_to(REPO)) if p.is_absolute() and p.is_relative_to(REPO) else arg


def run_variant(variant, runs: Path, reuse: bool) -> dict:
    name, config, overrides, desc = variant
    run = runs / name
    cmd = command(name, config, overrides, runs)
    shown = shlex.join(["python", *(_rel(c) for c in cmd[1:])])
    stamp = run / "command.txt"
    if not (reuse and stamp.is_file() and stamp.read_text() == shown and (run / "summary.json").is_file()):
        print(f"[{name}] {shown}", flush=True)
        subprocess.run(cmd, cwd=REPO, check=True)
        stamp.write_text(shown)
    return dict(name=name, config=config, overrides=overrides, description=desc, command=shown,
                metrics=metrics(run))


def table(rows: list[dict]) -> str:
    base = rows[0]["metrics"]
    pct = lambda k, r: ("" if r is rows[0] else  # noqa: E731
                        f" ({100 * (r['metrics'][k] / base[k] - 1):+.0f} %)")
    out = ["| variant | MLR change | stride length [m] | step length [m] | cadence [steps/min] "
           "| stride period [s] | speed [m/s] | CPG [Hz] | largest hip peak [Hz] | distance [m] "
           "| hip range [deg] | mean excitation | stalled | fell |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r["metrics"]
        out.append(
            f"| `{r['name']}` | {r['description']} | {m['stride_length_m']:.2f}{pct('stride_length_m', r)} "
            f"| {m['step_length_m']:.2f} | {m['cadence_steps_min']:.1f}{pct('cadence_steps_min', r)} "
            f"| {m['stride_period_s']:.2f} | {m['speed_m_s']:.2f}{pct('speed_m_s', r)} "
            f"| {m['cpg_frequency_hz']:.3f} | {m['f_hip_peak_hz']:.3f} | {m['distance_m']:.2f} "
            f"| {m['hip_range_deg']:.0f}"
            f"{pct('hip_range_deg', r)} | {m['mean_excitation']:.3f} "
            f"| {100 * m['stalled_fraction']:.0f} % | {'yes' if m['fell'] else 'no'} |")
    return "\n".join(out)


METHODS_MD = f"""
Methods (no gait events: the feet chatter, so event-based strides are meaningless here):
- **stride period** = 1 / the largest FFT peak of the right hip angle after {SKIP_S:g} s
  within 0.6–1.4 × the CPG frequency (the gait-cycle fundamental); **cadence** = 2 × 60 /
  period (two steps per stride, legs in anti-phase). **largest hip peak**: the same FFT
  without the band; where it differs from the CPG frequency (a harmonic or a slower
  sub-rhythm) the hip no longer follows the rhythm one cycle per CPG cycle and the
  cadence/stride columns describe the CPG-locked component only.
- **speed** = pelvis x gained from {SKIP_S:g} s to the end / elapsed time;
  **stride length** = speed × stride period; **step length** = stride length / 2.
- **CPG** = `cpg_frequency_hz` of `summary.json` (FFT of the first RG half-centre after
  `objective.skip_s`); **distance** = `distance_m` (whole 10 s); **hip range** = right hip
  max − min after {SKIP_S:g} s; **mean excitation** = mean over the 18 muscles and the
  samples after {SKIP_S:g} s; **stalled** = share of the time after {SKIP_S:g} s with a
  trailing 1-s mean pelvis speed below {STALL_M_S:g} m/s (walk–stall gaits: their speed
  and stride length average walking and stalls); **fell** from `summary.json`.
- Percentages are relative to `normal`. The model is planar (2-D sagittal), so step
  **width** cannot be represented: the thesis's "narrow steps" can only be read as short
  steps here. All runs are in the supportive harness.
"""


def main(argv=None) -> int:
    global PARAMS
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, default=REPO / "runs" / "parkinson")
    ap.add_argument("--params", default=PARAMS,
                    help=f"parameter file of the normal walk (default {PARAMS}; the H200 gait "
                         "sweeps/retired/muscle8_walk_h200.json responds to theta_MLR, the H100 gait barely)")
    ap.add_argument("--md", type=Path, default=REPO / "docs" / "results" / "parkinson_table.md")
    ap.add_argument("--json", type=Path, default=REPO / "docs" / "results" / "parkinson_table.json")
    ap.add_argument("--dose", action="store_true",
                    help="also run each MLR signal alone over a range (second table)")
    ap.add_argument("--reuse", action="store_true",
                    help="skip a variant whose run folder has the same command recorded")
    args = ap.parse_args(argv)
    PARAMS = args.params
    rows = [run_variant(v, args.runs, args.reuse) for v in VARIANTS]
    dose = [rows[0]] + [run_variant(v, args.runs, args.reuse) for v in DOSE] if args.dose else []
    md = (f"# Parkinsonian variants of the muscle8 walk (thesis §5.3.1)\n\n"
          f"Written by `python scripts/research/parkinson_table.py{' --dose' if dose else ''}`; 10-s runs of "
          f"`python -m mjxgait.simulate` with `--params {PARAMS}` (commands in "
          f"`{args.json.name}`), in the supportive harness.\n\n{table(rows)}\n{METHODS_MD}")
    if dose:
        md += ("\n## Response to each MLR signal alone (`--dose`)\n\n"
               "θ_MLR at α_MLR = 1, then α_MLR at θ_MLR = 0; same methods.\n\n" + table(dose) + "\n")
    args.md.parent.mkdir(parents=True, exist_ok=True)
    args.md.write_text(md)
    args.json.write_text(json.dumps(clean_json(dict(skip_s=SKIP_S, params=PARAMS, variants=rows,
                                                    dose=dose[1:])), indent=1, allow_nan=False))
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
