"""Figures a person looks at after a run (matplotlib, Agg backend, PNG files).

All functions take numpy arrays of ONE candidate (no batch axis) and write one PNG.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .types import JOINT_NAMES, MUSCLE_NAMES, MUSCLES_PER_LEG  # noqa: E402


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
    n = ref_mean.shape[-1]
    x = np.mod(t / period - phase / period, 1.0) * n
    i0 = np.floor(x).astype(int) % n
    f = x - np.floor(x)
    i1 = (i0 + 1) % n
    m = ref_mean[..., i0] * (1 - f) + ref_mean[..., i1] * f
    s = ref_std[..., i0] * (1 - f) + ref_std[..., i1] * f
    return m, s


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
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    for i, side in enumerate(("right", "left")):
        axes[i].plot(t, grf_heel[:, i], label="heel")
        axes[i].plot(t, grf_toe[:, i], label="toe")
        axes[i].set_ylabel(f"{side} [BW]")
        axes[i].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle("vertical ground reaction forces", fontsize=10)
    return _save(fig, path)


def pelvis(t, pelvis_pos, pelvis_vel, path, window_s: float = 1.0) -> Path:
    """Pelvis height and forward speed with its moving average (Fig. 5.9, 5.20)."""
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
    axes[1].set_ylabel("forward speed [m/s]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def muscles(t, excitation, activation, path) -> Path:
    """Excitation and activation of the right-leg muscles (Fig. 5.18)."""
    n = len(MUSCLES_PER_LEG)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.1 * n + 1), sharex=True)
    for i, m in enumerate(MUSCLES_PER_LEG):
        axes[i].plot(t, excitation[:, i], "C0", lw=0.8, label="excitation")
        axes[i].plot(t, activation[:, i], "C3", lw=1.2, label="activation")
        axes[i].set_ylim(-0.05, 1.05)
        axes[i].set_ylabel(m, rotation=0, ha="right", fontsize=8)
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def controller_signals(t, aux: dict, path, cpg_names=None) -> Path | None:
    """RG / PF / MN signals of the spinal network (Fig. 5.13, 5.17), if recorded."""
    keys = [k for k in ("rg", "pf", "mn") if k in aux]
    if not keys:
        return None
    fig, axes = plt.subplots(len(keys), 1, figsize=(9, 2.3 * len(keys)), sharex=True, squeeze=False)
    for ax, k in zip(axes[:, 0], keys):
        a = np.asarray(aux[k]).reshape(len(t), -1)
        n_show = min(a.shape[1], 8)
        for i in range(n_show):
            lab = f"{k}[{i}]"
            if cpg_names is not None and a.shape[1] == 2 * len(cpg_names):
                lab = f"{cpg_names[i // 2]}.{'FE'[i % 2]}"
            ax.plot(t, a[:, i], lw=0.9, label=lab)
        ax.set_ylabel(k.upper())
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=4, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


__all__ = ["score_history", "joint_angles", "ground_forces", "pelvis", "muscles",
           "controller_signals", "MUSCLE_NAMES"]
