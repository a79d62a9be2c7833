"""``thesis.md``, ``thesis.json`` and the figures of :func:`mjxgait.output.thesis.run_thesis`,
and the comparison of the parkinsonian doses with clinical data.

Clinical sources (people with Parkinson's disease, on medication, against healthy
controls, self-selected speed):

- Zanardi et al. 2021, Sci Rep 11:752 (meta-analysis of 72 studies, 1510 PD / 1517
  controls): overground speed 0.17 m/s slower; stride length shorter, cadence higher,
  double support longer, swing shorter (pooled as standardised mean differences; only the
  speed difference is given in m/s).
- Frenkel-Toledo et al. 2005, JNER 2:23 (36 PD at Hoehn & Yahr 2-2.5, 30 controls):
  speed 1.12 +- 0.15 vs 1.24 +- 0.18 m/s, stride 1.25 +- 0.16 vs 1.33 +- 0.11 m (mean +- SD).
  :data:`CLINICAL` gives the 95 % confidence interval of each difference, computed here from
  those means and SDs (Welch, normal approximation: diff +- 1.96 sqrt(s1^2/n1 + s2^2/n2)).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def _welch_ci(m1, s1, n1, m0, s0, n0) -> tuple[float, float]:
    d, se = m1 - m0, math.sqrt(s1 ** 2 / n1 + s0 ** 2 / n0)
    return (round(d - 1.96 * se, 3), round(d + 1.96 * se, 3))


#: clinical differences PD - healthy: interval [lo, hi] (None = direction only: +1 / -1)
CLINICAL = {
    "frenkel_toledo_2005": {
        "speed_m_s": _welch_ci(1.12, 0.15, 36, 1.24, 0.18, 30),          # (-0.201, -0.039)
        "stride_length_m": _welch_ci(1.25, 0.16, 36, 1.33, 0.11, 30),    # (-0.145, -0.015)
    },
    "zanardi_2021": {"speed_m_s": -0.17, "stride_length_m": -1, "cadence_steps_min": +1,
                     "double_support": +1},
}
#: the clinical direction of each measure's change (Zanardi 2021; stride-time CV higher in PD:
#: Frenkel-Toledo 2005)
DIRECTION = {"speed_m_s": -1, "stride_length_m": -1, "cadence_steps_min": +1, "double_support": +1,
             "stride_time_cv": +1}
HEALTHY_BANDS = {"speed_m_s": (1.0, 1.5), "cadence_steps_min": (90.0, 130.0),
                 "double_support": (0.15, 0.32), "stance_fraction": (0.55, 0.68)}


def clinical_match(row: dict, healthy: dict) -> dict:
    """How one dose's change from the model's healthy gait compares with the clinical data:
    per measure the change, whether it is in the clinical direction, and whether speed and
    stride fall inside Frenkel-Toledo's confidence intervals (``within_ci``: both do)."""
    out = {}
    for m, sign in DIRECTION.items():
        a, b = row.get(m), healthy.get(m)
        d = None if a is None or b is None else round(a - b, 4)
        out[m] = {"change": d, "clinical_direction": None if d is None or d == 0 else bool(np.sign(d) == sign)}
    ft = CLINICAL["frenkel_toledo_2005"]
    ins = [out[m]["change"] is not None and ft[m][0] <= out[m]["change"] <= ft[m][1] for m in ft]
    out["within_ci"] = all(ins)
    out["within_ci_speed"], out["within_ci_stride"] = ins
    return out


def _fmt(x, nd=3):
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.{nd}g}" if abs(x) < 1e4 else f"{x:.0f}"
    return str(x)


def _outcome(d: dict) -> str:
    """"fell at T s" or "no fall" of an experiment's measures."""
    return f"fell at {_fmt(d['fall_time_s'])} s" if d["fell"] else "no fall"


def thesis_markdown(doc: dict) -> str:
    """One table of the thesis's numbers beside ours, then the dose-response table."""
    e = doc["experiments"]
    L = [f"# Thesis experiments on `{doc['gait']}`", "",
         f"Parameters: `{doc['params']}`; versions {doc['versions']}; code {doc['code_version']}.", "",
         "| experiment | thesis | ours |", "|---|---|---|"]
    if "balance" in e:
        b = e["balance"]
        L.append(f"| balance (§5.5), CPGs clamped, reflexes on, {b['duration_s']:g} s, no harness "
                 f"| the balance controller held about 3 s | {_outcome(dict(b, fall_time_s=b['stood_s'])) if b['fell'] else 'stood ' + _fmt(b['stood_s']) + ' s'}, "
                 f"drift {_fmt(b['pelvis_drift_m'])} m, mean activation {_fmt(b['mean_activation'])} |")
    if "fog" in e:
        f = e["fog"]
        L.append(f"| freezing (§5.3.3), θ_MLR = 5 in {f['t_on']:g}–{f['t_off']:g} s | muscles silent, "
                 f"the harness holds the body; it coasts ~1 s, then stops; after release ~2 s to "
                 f"about 1 m/s | speed {_fmt(f['speed_before_m_s'])} m/s before, "
                 f"{_fmt(f['speed_frozen_m_s'])} m/s frozen ({f['frozen_window_s'][0]:g}–{f['frozen_window_s'][1]:g} s), "
                 f"{_fmt(f['speed_after_m_s'])} m/s after; restart (1-s speed > {f['restart_speed_m_s']:g} m/s) "
                 f"{_fmt(f['restart_s'])} s after release; "
                 f"{_outcome(f)}; mean excitation "
                 f"{_fmt(f['mean_excitation_before'])} before, {_fmt(f['mean_excitation_frozen'])} frozen |")
    if "init" in e:
        i = e["init"]
        L.append(f"| initiation (§5.4), release at {i['t_release']:g} s from standing | accelerates until "
                 f"about 3 s, then about 1 m/s (Fig. 5.30, harness on) | "
                 f"{_fmt(i['speed_steady_m_s'])} m/s mean over {i['steady_window_s'][0]:g}–{i['steady_window_s'][1]:g} s; "
                 f"1-s speed > {i['walk_speed_m_s']:g} m/s {_fmt(i['walk_s'])} s after release; "
                 f"{_outcome(i)} |")
    if "parkinson" in e:
        p = e["parkinson"]
        L.append("| parkinsonian gait (§5.3.1) | \"slow, narrow steps\", no numbers | the dose table below |")
        L += ["", f"## Parkinsonian dose–response ({p['duration_s']:g}-s runs, measured after {p['skip_s']:g} s)", "",
              "Changes are dose minus the model's healthy gait (the first row of each signal). "
              "Clinical: speed and stride inside the 95 % CI of Frenkel-Toledo et al. 2005 "
              f"(speed {CLINICAL['frenkel_toledo_2005']['speed_m_s']} m/s, stride "
              f"{CLINICAL['frenkel_toledo_2005']['stride_length_m']} m); directions of Zanardi et al. 2021 "
              "(speed −0.17 m/s, stride ↓, cadence ↑, double support ↑) and stride-time CV ↑. "
              "The model is planar: step width cannot be shown.", "",
              "| signal | dose | speed m/s | stride m | cadence /min | double support | stance | stride CV | stalled | fell | Δspeed | Δstride | in CI | clinical direction (stride, cadence, DS, CV) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in p["rows"]:
            c = clinical_match(r, p["healthy"])
            dirs = ", ".join(_fmt(c[m]["clinical_direction"]) for m in
                             ("stride_length_m", "cadence_steps_min", "double_support", "stride_time_cv"))
            L.append(f"| {r['signal']} | {r['dose']:g} | {_fmt(r['speed_m_s'])} | {_fmt(r['stride_length_m'])} | "
                     f"{_fmt(r['cadence_steps_min'], 4)} | {_fmt(r['double_support'])} | {_fmt(r['stance_fraction'])} | "
                     f"{_fmt(r['stride_time_cv'], 2)} | {_fmt(r['stalled_fraction'], 2)} | {_fmt(r['fell'])} | "
                     f"{_fmt(c['speed_m_s']['change'])} | {_fmt(c['stride_length_m']['change'])} | "
                     f"{_fmt(c['within_ci'])} | {dirs} |")
        L += ["", "Monotonic over the shipped doses (None = not monotonic):", "",
              "| signal | " + " | ".join(p["monotonic"][next(iter(p["monotonic"]))].keys()) + " |",
              "|---|" + "---|" * len(p["monotonic"][next(iter(p["monotonic"]))]) ]
        for sig, d in p["monotonic"].items():
            L.append(f"| {sig} | " + " | ".join(_fmt(v) for v in d.values()) + " |")
        L += ["", "Doses inside both confidence intervals: "
              + (", ".join(f"{r['signal']} = {r['dose']:g}" for r in p["rows"]
                           if clinical_match(r, p["healthy"])["within_ci"]) or "none")]
    L += ["", "Run times [s]: " + ", ".join(f"{k} {v:g}" for k, v in doc["wall_s"].items())]
    return "\n".join(L) + "\n"


def _m_s(x) -> str:
    return "n/a" if x is None else f"{x:.2f} m/s"


def experiment_title(name: str, d: dict, gait: str) -> str:
    """The title of ``fog_speed.png`` / ``init_speed.png``: the command given and what the run
    measured (``d``: the experiment's entry of thesis.json), never an outcome it did not show
    (a "freeze" where the gait kept walking)."""
    fell = f"fell at {d['fall_time_s']:.2f} s" if d.get("fall_time_s") is not None else "fell"
    if name == "fog":
        what = fell if d["fell"] else (f"speed {_m_s(d.get('speed_before_m_s'))} before, "
                                       f"{_m_s(d.get('speed_frozen_m_s'))} while commanded")
        return f"freeze command (θ_MLR = 5) on {gait}: {what}"
    what = fell if d["fell"] else f"steady speed {_m_s(d.get('speed_steady_m_s'))}"
    return f"CPG release from standing on {gait}: {what}"


def thesis_figures(doc: dict, out: Path) -> list[Path]:
    """fog_speed.png, init_speed.png and dose_response.png (those whose experiment ran)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    e, files = doc["experiments"], []
    for name, key in (("fog", "fog_speed.png"), ("init", "init_speed.png")):
        if name not in e:
            continue
        d = e[name]
        t = np.asarray(d["speed_trace"]["t"], float)
        v = np.asarray([np.nan if x is None else x for x in d["speed_trace"]["v1"]], float)
        fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
        ax.plot(t, v, color="C0", label="pelvis speed, trailing 1-s mean")
        if name == "fog":
            ax.axvspan(d["t_on"], d["t_off"], color="0.85", label="θ_MLR = 5")
        else:
            ax.axvline(d["t_release"], color="0.5", ls="--", label="CPG release")
        ax.set_title(experiment_title(name, d, doc["gait"]))
        ax.axhline(0.8, color="C3", lw=0.8, ls=":", label="0.8 m/s")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("speed [m/s]")
        ax.legend(loc="lower right", fontsize=8)
        fig.savefig(out / key, dpi=110)
        plt.close(fig)
        files.append(out / key)
    if "parkinson" in e:
        p = e["parkinson"]
        ms = ("speed_m_s", "stride_length_m", "cadence_steps_min", "double_support", "stride_time_cv")
        sigs = list(p["monotonic"])
        fig, axs = plt.subplots(len(ms), len(sigs), figsize=(3.2 * len(sigs), 2.0 * len(ms)),
                                constrained_layout=True, squeeze=False)
        for j, sig in enumerate(sigs):
            rs = [r for r in p["rows"] if r["signal"] == sig]
            x = [r["dose"] for r in rs]
            for i, m in enumerate(ms):
                ax = axs[i, j]
                y = [np.nan if r[m] is None else r[m] for r in rs]
                ax.plot(x, y, "o-", color="C0")
                for r in rs:
                    if r["fell"]:
                        ax.axvline(r["dose"], color="C3", alpha=0.4, lw=2)
                if m in HEALTHY_BANDS:
                    ax.axhspan(*HEALTHY_BANDS[m], color="C2", alpha=0.15, label="healthy band")
                if i == 0:
                    ax.set_title(sig)
                if j == 0:
                    ax.set_ylabel(m)
                if i == len(ms) - 1:
                    ax.set_xlabel("dose")
        fig.suptitle(f"parkinsonian dose–response on {doc['gait']} (green: healthy band; red: the run fell)")
        fig.savefig(out / "dose_response.png", dpi=100)
        plt.close(fig)
        files.append(out / "dose_response.png")
    return files


def write_thesis(doc: dict, out: Path) -> list[Path]:
    """thesis.json, thesis.md and the figures into ``out``; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if "parkinson" in doc["experiments"]:
        p = doc["experiments"]["parkinson"]
        for r in p["rows"]:
            r["clinical"] = clinical_match(r, p["healthy"])
    (out / "thesis.json").write_text(json.dumps(doc, indent=1, default=float))
    (out / "thesis.md").write_text(thesis_markdown(doc))
    return [out / "thesis.json", out / "thesis.md", *thesis_figures(doc, out)]

