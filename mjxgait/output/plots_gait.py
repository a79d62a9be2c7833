"""Figures of the robust gait measures: vGRF against the human reference, a gait diagram,
and the joint angles and muscles per gait cycle (mean ± SD of the run's strides against the
human reference, the gait lab's way). numpy arrays of ONE candidate (no batch axis), one PNG
each. Where a foot has no complete stride the figure says so instead of drawing its curve.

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
from mjxgait.core.types import JOINT_NAMES, MUSCLES_PER_LEG  # noqa: E402
from mjxgait.output.plots import _save, cycle_average  # noqa: E402

FOOT = ("right", "left")
#: Per foot line styles of the per-cycle figures: the right foot wide and solid, the left narrow
#: and dashed on top of it, so that a symmetric gait's two identical curves both show.
FOOT_STYLE = ({"color": "C0", "ls": "-", "lw": 2.6, "zorder": 2},
              {"color": "C1", "ls": "--", "lw": 1.3, "zorder": 3})
FOOT_LABEL = ("sim right (solid)", "sim left (dashed, drawn over right)")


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
        ax[0].plot(100 * np.arange(cyc.shape[1]) / cyc.shape[1], cyc[s], label=FOOT_LABEL[s], **FOOT_STYLE[s])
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
        ax[1].plot(u, g[s], label=FOOT_LABEL[s], **FOOT_STYLE[s])
        for j, lab in enumerate(("1st peak", "trough", "2nd peak")):
            win = ((u <= 50), (u >= 30) & (u <= 70), (u >= 50))[j]
            if np.isfinite(pk[s, j]):
                k = np.nonzero(win)[0][np.argmin(np.abs(g[s][win] - pk[s, j]))]
                ax[1].plot(u[k], g[s, k], f"C{s}o", ms=4)
    ax[1].set(xlabel="stance [% from initial contact to toe-off]", ylabel="vertical GRF [body weights]")
    ax[1].set_title("vGRF over stance (dots: peaks in 0–50 and 50–100 %,\ntrough in 30–70 %)",
                    fontsize=10)
    missing = no_stride_note(_n_strides(m, cyc))
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
        if missing:
            a.text(0.5, 0.5, missing, transform=a.transAxes, ha="center", va="center", fontsize=8,
                   color="C3", bbox=dict(fc="w", ec="C3", alpha=0.9), gid="no_stride")
    fig.suptitle(_contact_note(m), fontsize=9)
    return _save(fig, path)


def _n_strides(m, cyc) -> np.ndarray:
    """Complete strides per foot (2,): ``m.n_strides``, else whether the mean cycle is finite."""
    n = getattr(m, "n_strides", None)
    if n is not None:
        return np.asarray(n, int)
    return np.all(np.isfinite(np.asarray(cyc, float)), -1).astype(int)


def no_stride_note(n_strides) -> str:
    """'' when both feet have a complete stride (n_strides (2,) [right, left]), else the text
    a figure shows instead of the missing simulated curves."""
    n = np.asarray(n_strides, int)
    if np.all(n > 0):
        return ""
    feet = " or ".join(FOOT[s] for s in (0, 1) if n[s] <= 0)
    return (f"no complete {feet} stride in this run\n(a stride: initial contact to the next\n"
            f"initial contact of the same foot),\nso no simulated curve")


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
                label=f"{FOOT[s]} loaded (>{on} BW)")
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
    h, lab = ax.get_legend_handles_labels()            # two rows: right above left per column
    order = sorted(range(len(lab)), key=lambda i: (0 if "stance" in lab[i] else 1 if "loaded" in lab[i] else 2, i))
    ax.legend([h[i] for i in order], [lab[i] for i in order], fontsize=7, ncol=(len(lab) + 1) // 2,
              loc="upper center", bbox_to_anchor=(0.5, -0.3))
    ax.grid(alpha=0.3, axis="x")
    return _save(fig, path)


def gait_figures(tr, m, ref, out, *, skip_s: float = 0.0) -> dict:
    """Both figures for one candidate -> {name: path}. ``tr``: one-candidate Trajectory
    (numpy), ``m``: one-candidate GaitMeasures, ``ref``: full ``Reference``."""
    out = Path(out)
    return {"gait_grf": grf_vs_reference(m, ref, out / "gait_grf.png"),
            "gait_diagram": gait_diagram(tr.t, tr.grf_heel, tr.grf_toe, tr.alive,
                                         out / "gait_diagram.png", skip_s=skip_s)}


# ------------------------------------------------------------- per gait cycle (the gait lab's way)
def stride_windows(t, hs, *, skip_s: float = 0.0) -> list[list[tuple[float, float]]]:
    """The strides of each foot, [right, left], as (start, end) times [s]: consecutive
    initial contacts of that foot, ``hs`` (2, K) sample indices into ``t`` (T) with T where
    there is none (``GaitMeasures.hs``, the events of :mod:`mjxgait.analysis.gait.events`),
    the first at ``t >= skip_s`` [s]: the strides the gait measures count."""
    t = np.asarray(t, float)
    out = []
    for h in np.asarray(hs, int):
        h = h[h < len(t)]
        out.append([(float(t[a]), float(t[b])) for a, b in zip(h[:-1], h[1:]) if t[a] >= skip_s - 1e-6])
    return out


def _closed(ref_phase, *curves):
    """A periodic reference cycle on 0..100 % with its first sample repeated at 100 %."""
    ph = np.append(100 * np.asarray(ref_phase, float), 100.0)
    return (ph, *(np.append(c, c[..., :1], -1) for c in curves))


def _foot_label(s: int, n: int) -> str:
    return f"sim {FOOT[s]} ({('solid', 'dashed')[s]}), mean ± SD of {n} strides"


def _mean_sd(ax, t, x, strides, s, n_points):
    """Draw the mean ± SD over ``strides`` of x (T,) on 0..100 % of the cycle, foot s's style;
    the mean line has gid ``mean_<foot>``. Returns the mean (n_points,)."""
    u, mean, sd = cycle_average(t, x, strides, n_points)
    ax.fill_between(100 * u, mean - sd, mean + sd, color=FOOT_STYLE[s]["color"], alpha=0.15, lw=0)
    ax.plot(100 * u, mean, label=_foot_label(s, len(strides)), gid=f"mean_{FOOT[s]}", **FOOT_STYLE[s])
    return mean


def joint_angles_per_cycle(t, joint_angle, strides, ref, path, *, n_points: int = 101) -> Path:
    """Hip, knee and ankle angles [deg, OpenSim signs] over the gait cycle, 0-100 % from
    initial contact: mean ± SD over each foot's ``strides`` (:func:`stride_windows`; the left
    joints over the left strides, from left initial contact) against the human mean ± SD of
    the right joints (the reference is symmetric; its cycle starts at right heel strike).
    t (T,) [s], joint_angle (T, 6) [rad] in ``JOINT_NAMES`` order (right hip, knee, ankle,
    then left)."""
    t = np.asarray(t, float)
    q = np.degrees(np.asarray(joint_angle, float))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.9))
    n = [len(strides[0]), len(strides[1])]
    for j, ax in enumerate(axes):
        name = JOINT_NAMES[j].removesuffix("_r")
        if JOINT_NAMES[j] in ref.signal_names:
            k = ref.index(JOINT_NAMES[j])
            ph, m, s = _closed(ref.phase, np.degrees(np.asarray(ref.mean[k], float)),
                               np.degrees(np.nan_to_num(np.asarray(ref.std[k], float))))
            ax.fill_between(ph, m - s, m + s, color="0.82", label="human mean ± SD")
            ax.plot(ph, m, color="k", lw=1.2, label="human mean")
        for side in (0, 1):
            if n[side]:
                _mean_sd(ax, t, q[:, 3 * side + j], strides[side], side, n_points)
        ax.set(xlim=(0, 100), xlabel="gait cycle [% from initial contact]", ylabel=f"{name} angle [deg]")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    note = no_stride_note(n)
    if note:
        for ax in axes:
            ax.text(0.5, 0.5, note, transform=ax.transAxes, ha="center", va="center", fontsize=7,
                    color="C3", bbox=dict(fc="w", ec="C3", alpha=0.9), gid="no_stride")
    axes[0].legend(fontsize=7)
    fig.suptitle("joint angles per gait cycle, each leg from its own initial contact "
                 "(human: from heel strike; time series: joint_angles_time.png)", fontsize=9)
    return _save(fig, path)


def emg_on_intervals(envelope, on_frac: float = 0.3) -> list[tuple[float, float]]:
    """On intervals [% of the cycle] of a periodic EMG envelope (n,) on ``arange(n)/n``: where
    it is at least ``on_frac`` of its peak, as (start, width) pairs for ``broken_barh``; an
    interval across 100 % is split in two."""
    e = np.asarray(envelope, float)
    on = e >= on_frac * np.max(e)
    step = 100.0 / len(e)
    edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
    a, b = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(step * i, step * (k - i)) for i, k in zip(a, b)]


def muscles_per_cycle(t, excitation, activation, strides, ref, path, *, on_frac: float = 0.3,
                      n_points: int = 101) -> Path:
    """Excitation and activation [0-1] of every muscle over the gait cycle, 0-100 % from
    initial contact, one column per leg (each leg over its own strides, :func:`stride_windows`):
    activation mean ± SD, excitation mean, against the human EMG of the muscle where the
    reference has it (``emg.<muscle>_r``, peak 1; the left leg from left initial contact has
    the same curve): its envelope scaled to the peak of the simulated mean activation, and
    its on timing (envelope >= ``on_frac`` of its peak, :func:`emg_on_intervals`) as a bar
    along the top. t (T,) [s]; excitation, activation (T, 18) in ``MUSCLE_NAMES`` order."""
    t = np.asarray(t, float)
    nm = len(MUSCLES_PER_LEG)
    fig, axes = plt.subplots(nm, 2, figsize=(11, 1.05 * nm + 1.6), sharex=True, sharey=True, squeeze=False)
    n = [len(strides[0]), len(strides[1])]
    for leg in (0, 1):
        for i, mus in enumerate(MUSCLES_PER_LEG):
            ax = axes[i, leg]
            k = leg * nm + i
            peak = 1.0
            if n[leg]:
                u, act, sd = cycle_average(t, np.asarray(activation, float)[:, k], strides[leg], n_points)
                _, exc, _ = cycle_average(t, np.asarray(excitation, float)[:, k], strides[leg], n_points)
                ax.fill_between(100 * u, act - sd, act + sd, color="C3", alpha=0.2, lw=0)
                ax.plot(100 * u, exc, "C0", lw=0.8, label="excitation, mean")
                ax.plot(100 * u, act, "C3", lw=1.4, label="activation, mean ± SD", gid=f"mean_{FOOT[leg]}")
                peak = max(float(np.max(act)), 1e-3)
            name = f"emg.{mus}_r"
            if name in ref.signal_names:
                r = ref.index(name)
                env = np.asarray(ref.mean[r], float)
                ph, m, s = _closed(ref.phase, peak * env, peak * np.nan_to_num(np.asarray(ref.std[r], float)))
                ax.fill_between(ph, m - s, m + s, color="0.85", lw=0, zorder=0)
                ax.plot(ph, m, color="0.4", lw=1.0, zorder=1, label="human EMG envelope (scaled)")
                ax.broken_barh(emg_on_intervals(env, on_frac), (1.0, 0.06), color="0.3",
                               label=f"human EMG on (≥ {100 * on_frac:.0f} % of its peak)", gid="emg_on")
            ax.set_ylim(-0.05, 1.1)
            ax.set_xlim(0, 100)
            ax.grid(alpha=0.3)
            if leg == 0:
                ax.set_ylabel(mus, rotation=0, ha="right", va="center", fontsize=8)
        axes[0, leg].set_title(f"{FOOT[leg]} leg ({n[leg]} strides)", fontsize=9)
        axes[-1, leg].set_xlabel(f"gait cycle [% from {FOOT[leg]} initial contact]")
    note = no_stride_note(n)
    if note:
        fig.text(0.5, 0.5, note, ha="center", va="center", fontsize=9, color="C3",
                 bbox=dict(fc="w", ec="C3", alpha=0.95), gid="no_stride")
    handles = {}
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    labels = list(handles)
    fig.legend([handles[x] for x in labels], labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.suptitle("muscle excitation and activation [0-1] per gait cycle "
                 "(time series: muscles_time.png)", fontsize=10)
    fig.tight_layout(rect=(0, 0.035, 1, 1))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cycle_figures(tr, m, ref, out, *, skip_s: float = 0.0) -> dict:
    """The per-cycle joint-angle and muscle figures of one candidate -> {name: path}:
    ``joint_angles.png`` and ``muscles.png``. ``tr``: one-candidate Trajectory (numpy), ``m``:
    its GaitMeasures (the strides: ``m.hs``), ``ref``: the full ``Reference``."""
    out = Path(out)
    strides = stride_windows(tr.t, m.hs, skip_s=skip_s)
    return {"joint_angles": joint_angles_per_cycle(tr.t, tr.joint_angle, strides, ref, out / "joint_angles.png"),
            "muscles": muscles_per_cycle(tr.t, tr.excitation, tr.activation, strides, ref, out / "muscles.png")}
