"""Heat map of a sensitivity map (``python -m mjxgait.sensitivity``): parameters x
measures, parameters grouped by their name prefix (:func:`mjxgait.analysis.sensitivity.
param_groups`), one PNG."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt   # the backend is the CLI's choice (MPLBACKEND=Agg)
import numpy as np

from mjxgait.analysis.sensitivity import group_kind, param_groups


def heatmap(names, measures, units, values, significant, path, *, title: str = "", cpg_names=()) -> Path:
    """Write the heat map of ``values`` (D, M) (normalised sensitivities, d measure /
    d(param / range)) to ``path``; ``significant`` (D, M) bool marks the cells whose value
    differs from 0 (:func:`mjxgait.analysis.sensitivity.significant`).

    Each column is divided by its largest |value| (the colour compares parameters within a
    measure; the scale is in the column label), NaN cells are grey, and a dot marks a
    finite cell that is not significant. Rows keep the order of ``names``; a line and a
    label (group name and kind: CPG, network, reflex) separate the groups of
    :func:`param_groups`."""
    V = np.asarray(values, np.float64)
    D, M = V.shape
    scale = np.array([np.nanmax(np.abs(V[:, m])) if np.any(np.isfinite(V[:, m])) else np.nan
                      for m in range(M)])
    Z = V / np.where(scale > 0, scale, 1.0)
    fig_h = 2.6 + 0.2 * D
    fig, ax = plt.subplots(figsize=(4.2 + 0.55 * M, fig_h))
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.8")
    im = ax.imshow(np.ma.masked_invalid(Z), cmap=cmap, vmin=-1, vmax=1, aspect="auto",
                   interpolation="nearest")
    weak = np.isfinite(V) & ~np.asarray(significant, bool)
    yy, xx = np.nonzero(weak)
    ax.plot(xx, yy, ".", color="0.25", ms=3)
    groups = param_groups(names)
    short = []
    for g, a, b in groups:
        short += [n[len(g) + 1:] if n.startswith(g + ".") else n for n in names[a:b]]
    ax.set_yticks(range(D), short, fontsize=7)
    ax.set_xticks(range(M), [f"{m} [{u}]\nmax {s:.2g}" for m, u, s in zip(measures, units, scale)],
                  rotation=60, ha="left", fontsize=7)
    ax.xaxis.tick_top()
    for g, a, b in groups:
        if a > 0:
            ax.axhline(a - 0.5, color="k", lw=1.0)
        ax.annotate(f"{g} ({group_kind(g, cpg_names)})", xy=(0, (a + b - 1) / 2), xycoords=("axes fraction", "data"),
                    xytext=(-92, 0), textcoords="offset points", ha="right", va="center",
                    fontsize=8, fontweight="bold", annotation_clip=False)
    cb = fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    cb.set_label("d measure / d(param / range), / column max |.|", fontsize=8)
    if title:
        ax.set_xlabel(title, fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
