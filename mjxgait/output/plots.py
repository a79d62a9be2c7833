"""Figures a person looks at after a run (matplotlib, Agg backend, PNG files).

All functions take numpy arrays of ONE candidate (no batch axis) and write one PNG.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt   # the backend is the CLI's choice (MPLBACKEND=Agg), not set here
import numpy as np

from mjxgait.analysis.reference import periodic_interp
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES, MUSCLES_PER_LEG


def _save(fig, path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def score_history(history: np.ndarray, columns: list[str], path) -> Path:
    """Best-so-far, generation best and mean fitness per generation."""
    h = {c: history[:, i] for i, c in enumerate(columns)}
    fig, ax = plt.subplots(figsize=(6, 3.5))
    g = h["generation"]
    ax.plot(g, h["best_so_far"], "k-", lw=2, label="best so far")
    ax.plot(g, h["best"], "C0.-", label="generation best")
    ax.plot(g, h["mean"], "C1--", label="generation mean (finite)")
    ax.set(xlabel="generation", ylabel="fitness (higher is better)", title="CMA-ES progress")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def reference_overlay(t, sim, ref_mean, ref_std, period, phase):
    """Reference mean/std laid over time at the detected period [s] and phase shift [s]."""
    ph = np.asarray(t) / period - phase / period
    return periodic_interp(ref_mean, ph), periodic_interp(ref_std, ph)


def joint_angles(t, joint_angle, alive, reference, period, phase, path) -> Path:
    """Simulated joint angles (deg) over the human reference mean ± std (Fig. 5.19)."""
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for j, name in enumerate(JOINT_NAMES):
        ax = axes[j % 3, j // 3]
        y = np.degrees(joint_angle[:, j])
        y = np.where(alive, y, np.nan)
        if name in reference.signal_names and np.isfinite(period):
            k = reference.signal_names.index(name)
            m, s = reference_overlay(t, None, np.degrees(reference.mean[k]),
                                     np.degrees(np.nan_to_num(reference.std[k])), period, phase)
            ax.fill_between(t, m - s, m + s, color="0.8", label="human mean ± sd")
            ax.plot(t, m, color="0.5", lw=1)
        ax.plot(t, y, "C3", lw=1.2, label="simulated")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"joint angles vs reference (period {period:.2f} s)", fontsize=10)
    return _save(fig, path)


def ground_forces(t, grf_heel, grf_toe, path) -> Path:
    """Vertical heel and toe contact forces per foot [body weights]."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    for i, side in enumerate(("right", "left")):
        axes[i].plot(t, grf_heel[:, i], label="heel")
        axes[i].plot(t, grf_toe[:, i], label="toe")
        axes[i].set_ylabel(f"{side} foot [BW]")
        axes[i].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle("vertical ground reaction forces [body weights]", fontsize=10)
    return _save(fig, path)


def pelvis(t, pelvis_pos, pelvis_vel, path, window_s: float = 1.0, segments=None) -> Path:
    """Pelvis height and forward speed with its trailing ``window_s`` moving average
    (Fig. 5.9, 5.20). ``segments`` (list of dicts with t0, t1, sigma_s,
    mean_speed_settled_m_s, settle_s, as in :func:`mjxgait.output.report.segment_summary`): the
    sigma_s changes are marked and each segment's settled mean speed is drawn."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    axes[0].plot(t, pelvis_pos[:, 1])
    axes[0].set_ylabel("pelvis height [m]")
    dt = t[1] - t[0] if len(t) > 1 else 1.0
    w = max(1, int(round(window_s / dt)))
    v = pelvis_vel[:, 0]
    axes[1].plot(t, v, alpha=0.4, label="speed")
    if len(v) >= w:
        ma = np.convolve(v, np.ones(w) / w, mode="valid")
        axes[1].plot(t[w - 1:], ma, "k", label=f"{window_s:g}-s moving average")
    for k, s in enumerate(segments or ()):
        if k:
            for ax in axes:
                ax.axvline(s["t0"], color="0.4", ls=":", lw=1)
        m = s.get("mean_speed_settled_m_s")
        if m is not None and np.isfinite(m):
            a = s["t0"] + s.get("settle_s", 0.0)
            axes[1].plot([a, s["t1"]], [m, m], "C3-", lw=2,
                         label="segment mean after settling" if k == 0 else None)
            axes[1].annotate(f"σs {s['sigma_s']:g}: {m:.2f} m/s", (0.5 * (a + s["t1"]), m),
                             xytext=(0, 14), textcoords="offset points", color="C3", fontsize=8,
                             ha="center", bbox=dict(fc="w", ec="none", alpha=0.8, pad=1))
    axes[1].set_ylabel("forward speed [m/s]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=8)
    axes[0].set_title("pelvis height and forward speed", fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def _time_line(ax, x, y, t, norm, cmap="viridis"):
    """x vs y as one line coloured by time t; returns the LineCollection."""
    from matplotlib.collections import LineCollection
    pts = np.stack([x, y], -1)[:, None, :]
    lc = LineCollection(np.concatenate([pts[:-1], pts[1:]], 1), cmap=cmap, norm=norm, lw=0.9)
    lc.set_array(0.5 * (t[:-1] + t[1:]))
    ax.add_collection(lc)
    ax.plot(x[:1], y[:1], "ko", ms=4)
    ax.autoscale()
    return lc


def phase_diagrams(t, hip_angle, hip_vel, rg_f, rg_e, alive, path, marks=(), cpg_name="hip") -> Path:
    """Phase diagrams coloured by time (Fig. 5.3b, 5.5), one row per stretch between the
    ``marks`` (times of sigma_s changes; one row without): right hip angle vs its angular
    velocity, the right ``cpg_name`` RG flexor half-centre output vs its time derivative, and
    RG flexor vs extensor output. Black dot: start of the row. Derivatives are central
    differences of the recorded (100 Hz) signals."""
    t = np.asarray(t, np.float64)
    ok = np.asarray(alive, bool)
    dt = t[1] - t[0]
    edges = [-np.inf, *marks, np.inf]
    rows = len(edges) - 1
    norm = matplotlib.colors.Normalize(t[0], t[-1])
    d_rg = np.gradient(rg_f, dt)
    # antisymmetric half-centres (single_joint, Eq. 2.7): E = -F, the F-E diagram is a line
    anti = np.max(np.abs(rg_f + rg_e)) < 1e-4 * max(np.ptp(rg_f), 1e-9)
    cols = 2 if anti else 3
    fig, axes = plt.subplots(rows, cols, figsize=(4.3 * cols + 0.8, 3.4 * rows), squeeze=False,
                             layout="constrained")
    for r in range(rows):
        sel = (t > edges[r]) & (t <= edges[r + 1])
        so = sel & ok
        if sel.sum() < 2:
            continue
        when = "" if rows == 1 else f"{max(t[sel][0] - dt, 0):.0f}–{t[sel][-1]:.0f} s: "
        _time_line(axes[r, 0], np.degrees(hip_angle[so]), np.degrees(hip_vel[so]), t[so], norm)
        axes[r, 0].set(xlabel="right hip angle [deg]", ylabel="hip angular velocity [deg/s]",
                       title=f"{when}right hip joint")
        _time_line(axes[r, 1], rg_f[sel], d_rg[sel], t[sel], norm)
        axes[r, 1].set(xlabel=f"RG flexor output ({cpg_name}, right)", ylabel="d/dt [1/s]",
                       title=f"{when}RG flexor" + (" (extensor = −flexor exactly)" if anti else ""))
        if not anti:
            _time_line(axes[r, 2], rg_f[sel], rg_e[sel], t[sel], norm)
            axes[r, 2].set(xlabel="RG flexor output", ylabel="RG extensor output",
                           title=f"{when}RG flexor vs extensor")
        for ax in axes[r]:
            ax.grid(alpha=0.3)
            ax.title.set_fontsize(9)
    cb = fig.colorbar(matplotlib.cm.ScalarMappable(norm, "viridis"), ax=axes, fraction=0.03, pad=0.01)
    cb.set_label("time [s]")
    for m in marks:
        cb.ax.axhline(m, color="r", lw=2)
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def segment_frequencies(t, sigma_s, crossings, segments, path) -> Path:
    """sigma_s schedule (top) and the RG rhythm (bottom): cycle-by-cycle frequency from
    successive upward crossings, each segment's settled RG (crossings) and hip-angle (FFT)
    frequency, and Eq. 5.1 where it applies (``f_eq51_hz`` not None)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True, gridspec_kw={"height_ratios": [1, 2.5]})
    axes[0].step(t, sigma_s, where="post", color="k")
    axes[0].set_ylabel("σs")
    tc = np.asarray(crossings)
    if len(tc) >= 2:
        axes[1].plot(0.5 * (tc[1:] + tc[:-1]), 1.0 / np.diff(tc), "C0o", ms=3,
                     label="RG, cycle by cycle (upward crossings)")
    for k, s in enumerate(segments):
        a, b = s["t0"] + s.get("settle_s", 0.0), s["t1"]
        lab = (lambda x: x) if k == 0 else (lambda x: None)
        if s.get("f_eq51_hz") is not None:
            axes[1].plot([s["t0"], b], [s["f_eq51_hz"]] * 2, "k--", lw=1.5, label=lab("Eq. 5.1"))
        for key, style, name in (("f_rg_hz", "C0-", "RG, segment mean after settling"),
                                 ("f_hip_hz", "C3-", "hip angle, FFT after settling")):
            f = s.get(key)
            if f is not None and np.isfinite(f):
                axes[1].plot([a, b], [f, f], style, lw=2.5, alpha=0.7, label=lab(name))
        f = s.get("f_rg_hz")
        if f is not None and np.isfinite(f):
            txt = f"{f:.3f} Hz"
            if s.get("f_eq51_hz"):
                txt += f" ({100 * (f / s['f_eq51_hz'] - 1):+.1f} % vs Eq. 5.1)"
            axes[1].annotate(txt, (0.5 * (a + b), f), xytext=(0, 6), textcoords="offset points",
                             fontsize=8, ha="center", color="C0")
    for s in segments[1:]:
        for ax in axes:
            ax.axvline(s["t0"], color="0.4", ls=":", lw=1)
    axes[1].set(xlabel="time [s]", ylabel="frequency [Hz]")
    axes[1].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def muscles(t, excitation, activation, path) -> Path:
    """Excitation and activation [1] of every muscle (Fig. 5.18): one column per leg, one
    row per muscle (MUSCLE_NAMES order: right leg first)."""
    n = len(MUSCLES_PER_LEG)
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.05 * n + 1.2), sharex=True, sharey=True, squeeze=False)
    for leg, side in enumerate(("right", "left")):
        for i, m in enumerate(MUSCLES_PER_LEG):
            ax = axes[i, leg]
            k = leg * n + i
            ax.plot(t, excitation[:, k], "C0", lw=0.8, label="excitation")
            ax.plot(t, activation[:, k], "C3", lw=1.2, label="activation")
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
            if leg == 0:
                ax.set_ylabel(m, rotation=0, ha="right", va="center", fontsize=8)
        axes[0, leg].set_title(f"{side} leg", fontsize=9)
        axes[-1, leg].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, ncol=2, loc="upper right")
    fig.suptitle("muscle excitation and activation [0-1]", fontsize=10)
    return _save(fig, path)


SIGNAL_TITLES = {"rg": "RG (rhythm-generator half-centres)", "pf": "PF (pattern-formation neurons)",
                 "mn": "MN (motoneuron pools)"}
SIGNAL_SHORT = {"rg": "RG", "pf": "PF", "mn": "MN"}


def _signal_layers(t, aux: dict) -> dict:
    """{key: (T, legs, n_cpg, halves)} of the recorded RG / PF / MN outputs; an unknown
    layout becomes (T, 1, n, 1) (one panel, numbered curves)."""
    out = {}
    for k in ("rg", "pf", "mn"):
        if k in aux:
            a = np.asarray(aux[k], np.float64)
            if a.ndim != 4 or a.shape[1] != 2 or a.shape[3] != 2:
                a = a.reshape(len(t), 1, -1, 1)
            out[k] = a
    return out


def signal_cycles(t, aux: dict, *, skip_cycles: int = 1) -> np.ndarray:
    """Cycle starts [s] of the spinal rhythm: upward median crossings of the right leg's first
    CPG (the hip CPG), RG flexor minus extensor output; the first ``skip_cycles`` cycles
    (the start transient) are dropped. Empty without an RG or a rhythm."""
    from mjxgait.analysis.rhythm import upward_crossings

    rg = aux.get("rg")
    if rg is None:
        return np.zeros(0)
    rg = np.asarray(rg, np.float64)
    if rg.ndim != 4 or rg.shape[3] != 2 or len(t) < 3:
        return np.zeros(0)
    x = rg[:, 0, 0, 0] - rg[:, 0, 0, 1]
    tc = upward_crossings(x, float(t[1] - t[0]), t0=float(t[0]))
    return tc[skip_cycles:]


def regular_cycles(starts, min_len: float = 0.0) -> list[tuple[float, float]]:
    """(start, end) of the cycles between successive ``starts`` whose length is within
    2/3 … 3/2 of the median and at least ``min_len``: a stop of the rhythm (a freeze), a
    missed onset or noise is no cycle."""
    starts = np.asarray(starts, np.float64)
    if len(starts) < 2:
        return []
    d = np.diff(starts)
    med = float(np.median(d))
    if med < min_len:
        return []
    return [(float(a), float(b)) for a, b, x in zip(starts[:-1], starts[1:], d)
            if 2 / 3 * med <= x <= 1.5 * med]


def cycle_average(t, x, cycles, n: int = 101):
    """Mean and SD over ``cycles`` ((start, end) pairs [s]) of ``x`` (T, ...), each cycle
    resampled onto ``n`` phase points in [0, 1]: -> (phase (n,), mean (n, ...), sd (n, ...))."""
    t = np.asarray(t, np.float64)
    x = np.asarray(x, np.float64)
    flat = x.reshape(len(t), -1)
    u = np.linspace(0.0, 1.0, n)
    cyc = []
    for a, b in cycles:
        tt = a + u * (b - a)
        cyc.append(np.stack([np.interp(tt, t, flat[:, j]) for j in range(flat.shape[1])], -1))
    cyc = np.asarray(cyc).reshape(len(cyc), n, *x.shape[1:])
    return u, cyc.mean(0), cyc.std(0)


def controller_signals(t, aux: dict, path, cpg_names=None, *, cycles: int = 3,
                       window: tuple[float, float] | None = None) -> Path | None:
    """RG / PF / MN outputs [1] of the spinal network (Fig. 5.13, 5.17), if recorded: one
    row per layer. Left: the right and the left leg over a window of a few cycles (default
    the last ``cycles`` complete cycles of the rhythm, :func:`signal_cycles`; ``window`` =
    (t0, t1) [s] chooses another; the whole run when it has fewer than ``cycles`` + 1
    cycles). Right: the mean cycle of each leg over all cycles after the first, 0 % at the
    right hip CPG's flexor onset, ± SD shaded. Each CPG (``cpg_names``) has one colour,
    its flexor half solid and its extensor half dashed; one legend below the panels.
    ``aux[k]`` is (T, 2 legs, n_cpg, 2 [flexor, extensor])."""
    layers = _signal_layers(t, aux)
    if not layers:
        return None
    t = np.asarray(t, np.float64)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    starts = signal_cycles(t, aux)
    cyc = regular_cycles(starts, min_len=10 * dt)          # >= 10 samples a cycle: no noise
    have_cycles = len(cyc) >= 2
    if window is not None:
        w0, w1 = float(window[0]), float(window[1])
        what = f"{w0:g}–{w1:g} s"
    elif have_cycles and len(starts) >= cycles + 1:
        w0, w1 = float(starts[-1 - cycles]), float(starts[-1])
        what = f"the last {cycles} cycles ({w0:.1f}–{w1:.1f} s)"
    else:
        w0, w1 = float(t[0]), float(t[-1])
        what = f"the whole run ({w1 - w0 + dt:.1f} s)"
    sel = (t >= w0 - 1e-9) & (t <= w1 + 1e-9)
    keys = list(layers)
    legs = max(a.shape[1] for a in layers.values())
    cols = legs + (legs if have_cycles else 0)
    ratios = [2.2] * legs + ([1.0] * legs if have_cycles else [])
    fig, axes = plt.subplots(len(keys), cols, figsize=(3.4 * sum(ratios) + 0.6, 2.3 * len(keys) + 1.5),
                             squeeze=False, layout="constrained", gridspec_kw={"width_ratios": ratios})
    handles = {}
    ref_name = (list(cpg_names)[0] if cpg_names else "first CPG's")
    for r, k in enumerate(keys):
        a = layers[k]
        n_cpg = a.shape[2]
        names = (list(cpg_names) if cpg_names is not None and len(cpg_names) == n_cpg
                 else [f"cpg{i}" for i in range(n_cpg)])
        if have_cycles:
            u, mean, sd = cycle_average(t, a, cyc)
            lo, hi = float(np.min(a)), float(np.max(a))
            sd_lo, sd_hi = np.maximum(mean - sd, lo), np.minimum(mean + sd, hi)
        for leg in range(legs):
            side = ("right", "left")[leg] if a.shape[1] == 2 else "all"
            panels = [(axes[r, leg], t[sel], a[sel, leg], None)]
            if have_cycles:
                panels.append((axes[r, legs + leg], 100 * u, mean[:, leg], (sd_lo[:, leg], sd_hi[:, leg])))
            for p, (ax, x, y, s) in enumerate(panels):
                for c in range(n_cpg):
                    for h in range(a.shape[3]):
                        half = ("flexor", "extensor")[h] if a.shape[3] == 2 else ""
                        lab = f"{names[c]} {half}".strip()
                        (ln,) = ax.plot(x, y[:, c, h], color=f"C{c % 10}", ls="-" if h == 0 else "--",
                                        lw=1.0, label=lab)
                        handles.setdefault(lab, ln)
                        if s is not None:
                            ax.fill_between(x, s[0][:, c, h], s[1][:, c, h],
                                            color=f"C{c % 10}", alpha=0.12, lw=0)
                ax.grid(alpha=0.3)
                ax.set_ylabel("output [1]")
                if p == 0:
                    ax.set_title(f"{SIGNAL_TITLES.get(k, k)}, {side} leg", fontsize=9)
                    if r == len(keys) - 1:
                        ax.set_xlabel("time [s]")
                else:
                    ax.set_title(f"{SIGNAL_SHORT.get(k, k)}, {side} leg, mean cycle", fontsize=9)
                    ax.set_xlim(0, 100)
                    if r == len(keys) - 1:
                        ax.set_xlabel(f"cycle [% from right {ref_name} RG flexor onset]")
        for leg in range(a.shape[1], legs):
            axes[r, leg].set_visible(False)
            if have_cycles:
                axes[r, legs + leg].set_visible(False)
    avg = (f"; right: mean ± SD of {len(cyc)} cycles (mean period "
           f"{np.mean([b - a for a, b in cyc]):.2f} s)" if have_cycles else "")
    fig.suptitle(f"spinal network signals over {what}{avg}", fontsize=10)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 8), fontsize=7, frameon=False)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["score_history", "joint_angles", "ground_forces", "pelvis", "muscles",
           "controller_signals", "signal_cycles", "regular_cycles", "cycle_average", "phase_diagrams", "segment_frequencies", "MUSCLE_NAMES"]
