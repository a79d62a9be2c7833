"""Figures of the robust gait measures: vGRF against the human reference and a gait
diagram. numpy arrays of ONE candidate (no batch axis), one PNG each.

A stride starts at initial contact, the rising edge of the robust stance of
:mod:`mjxgait.analysis.gait.events` (called ``hs`` there): the first contact of any part of
the foot. It is a heel strike only where the heel lands first, so the figures say "initial
contact", and say so when the heel never carries load.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjxgait.analysis.gait.events import raw_onsets, stance_mask  # noqa: E402
from mjxgait.output.plots import _save  # noqa: E402

FOOT = ("right", "left")


def grf_vs_reference(m, ref, path) -> Path:
    """Per-foot vGRF [BW] (a) over the gait cycle (initial contact to initial contact, mean
    over strides) and (b) over stance (initial contact to toe-off) against the human
    reference mean +- SD (``grf.vertical_r`` of ``ref``, a ``Reference``; its stance = phase <
    toe_off_frac; the human cycle starts at heel strike). ``m``: one candidate's
    ``GaitMeasures`` (numpy); its ``heel_loading`` (share of stance with the heel loaded)
    says whether the heel takes part at all."""
    i = ref.index("grf.vertical_r")
    rm, rs = np.asarray(ref.mean[i], float), np.nan_to_num(np.asarray(ref.std[i], float))
    ph = 100 * np.asarray(ref.phase)
    cyc = np.asarray(m.cycle)[:, 3]                               # (2, n_ref)
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    ax[0].fill_between(ph, rm - rs, rm + rs, color="0.8", label="human mean ± SD")
    ax[0].plot(ph, rm, "k-", lw=1.5, label="human mean")
    for s in (0, 1):
        ax[0].plot(100 * np.arange(cyc.shape[1]) / cyc.shape[1], cyc[s], f"C{s}-", label=f"sim {FOOT[s]}")
    ax[0].set(xlabel="gait cycle [% from initial contact]", ylabel="vertical GRF [body weights]")
    ax[0].set_title("vGRF over the gait cycle, from initial contact", fontsize=10)
    to = ref.toe_off_frac if np.isfinite(ref.toe_off_frac) else 0.62
    sel = np.asarray(ref.phase) < to
    u_ref = 100 * np.asarray(ref.phase)[sel] / to
    ax[1].fill_between(u_ref, (rm - rs)[sel], (rm + rs)[sel], color="0.8", label="human mean ± SD")
    ax[1].plot(u_ref, rm[sel], "k-", lw=1.5, label="human mean")
    g = np.asarray(m.grf_stance)
    u = np.linspace(0, 100, g.shape[1])
    pk = np.asarray(m.grf_peaks_bw)
    for s in (0, 1):
        ax[1].plot(u, g[s], f"C{s}-", label=f"sim {FOOT[s]}")
        for j, lab in enumerate(("1st peak", "trough", "2nd peak")):
            win = ((u <= 50), (u >= 30) & (u <= 70), (u >= 50))[j]
            if np.isfinite(pk[s, j]):
                k = np.nonzero(win)[0][np.argmin(np.abs(g[s][win] - pk[s, j]))]
                ax[1].plot(u[k], g[s, k], f"C{s}o", ms=4)
    ax[1].set(xlabel="stance [% from initial contact to toe-off]", ylabel="vertical GRF [body weights]")
    ax[1].set_title("vGRF over stance (dots: peaks in 0–50 and 50–100 %,\ntrough in 30–70 %)",
                    fontsize=10)
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(_contact_note(m), fontsize=9)
    return _save(fig, path)


def _contact_note(m) -> str:
    """What initial contact is in this run: the human cycle starts at heel strike; say when
    the simulated heel never, or only partly, carries load."""
    hl = np.asarray(getattr(m, "heel_loading", np.full(2, np.nan)), float)
    base = "simulated strides start at initial contact, the human reference at heel strike"
    if not np.all(np.isfinite(hl)):
        return base
    if np.all(hl == 0):
        return base + "; the simulated heel never carries load (forefoot contact)"
    pct = [f"{100 * x:.1f}" if 0 < x < 0.1 else f"{100 * x:.0f}" for x in hl]
    return base + f"; heel loaded in {pct[0]} % / {pct[1]} % of stance (right / left)"


def gait_diagram(t, grf_heel, grf_toe, alive, path, *, on: float = 0.05, off: float = 0.02,
                 raw_threshold: float = 1e-3, skip_s: float = 0.0) -> Path:
    """Stance bars per foot over time (robust stance: hysteresis, bounce / tap / 0.2-s swing
    rules of ``mjxgait.analysis.gait.events``), loaded samples as ticks above the bars and raw
    contact onsets as crosses below (chatter). t (T,) [s]; grf_heel, grf_toe (T, 2) [BW];
    alive (T,)."""
    t = np.asarray(t, float)
    dt = float(t[1] - t[0])
    f = np.asarray(grf_heel, float) + np.asarray(grf_toe, float)
    alive = np.asarray(alive, bool)
    fig, ax = plt.subplots(figsize=(11, 2.8))
    for s in (0, 1):
        y = 1 - s
        ld, st = (np.array(x) & alive for x in stance_mask(np.nan_to_num(f[:, s]), dt, on=on, off=off))
        edges = np.diff(np.concatenate([[0], st.astype(int), [0]]))
        starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
        ax.broken_barh([(t[a] - dt, (b - a) * dt) for a, b in zip(starts, ends)], (y - 0.3, 0.6),
                       color=f"C{s}", alpha=0.7, label=f"{FOOT[s]} stance")
        ax.plot(t[ld], np.full(int(np.sum(ld)), y + 0.36), "|", color=f"C{s}", ms=3,
                label=f"{FOOT[s]} loaded (>{on} BW)" if s == 0 else None)
        ro = np.asarray(raw_onsets(np.nan_to_num(f[:, s]), raw_threshold)) & alive
        ax.plot(t[ro], np.full(int(ro.sum()), y - 0.4), "kx", ms=4,
                label=f"raw contact onset (>{raw_threshold} BW)" if s == 0 else None)
    if skip_s > 0:
        ax.axvspan(t[0] - dt, skip_s, color="0.9", zorder=-1, label="skipped (transient)")
    if not alive.all():
        ax.axvline(t[np.argmax(~alive)], color="r", ls="--", label="fall")
    ax.set(xlabel="time [s]", ylabel="foot", yticks=[1, 0], yticklabels=["right", "left"],
           ylim=(-0.6, 1.6), xlim=(t[0] - dt, t[-1]),
           title="gait diagram: stance bars per foot (gaps = swing)")
    ax.legend(fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.3))
    ax.grid(alpha=0.3, axis="x")
    return _save(fig, path)


def gait_figures(tr, m, ref, out, *, skip_s: float = 0.0) -> dict:
    """Both figures for one candidate -> {name: path}. ``tr``: one-candidate Trajectory
    (numpy), ``m``: one-candidate GaitMeasures, ``ref``: full ``Reference``."""
    out = Path(out)
    return {"gait_grf": grf_vs_reference(m, ref, out / "gait_grf.png"),
            "gait_diagram": gait_diagram(tr.t, tr.grf_heel, tr.grf_toe, tr.alive,
                                         out / "gait_diagram.png", skip_s=skip_s)}
