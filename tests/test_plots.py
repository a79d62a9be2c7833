"""Figures carry names, titles and units (issue 14): controller signals by CPG name and leg,
muscles per leg."""
import numpy as np

from mjxgait.output import plots


def _capture(monkeypatch):
    figs = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figs.append(fig) or path)
    return figs


def test_controller_signals_are_named_per_leg(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    t = np.arange(50) * 0.01
    aux = {k: np.random.default_rng(0).uniform(size=(50, 2, 3, 2)) for k in ("rg", "pf", "mn")}
    plots.controller_signals(t, aux, tmp_path / "c.png", ("hip", "knee", "ankle"))
    (fig,) = figs
    axes = fig.axes
    labels = {ln.get_label() for ax in axes for ln in ax.get_lines()}
    assert {"hip flexor", "knee extensor", "ankle flexor"} <= labels
    assert not any("[" in lab for lab in labels)                     # no rg[0]-style names
    titles = [ax.get_title() for ax in axes]
    assert any("RG" in s and "right leg" in s for s in titles) and any("MN" in s and "left leg" in s for s in titles)
    assert all(ax.get_ylabel() == "output [1]" for ax in axes) and fig._suptitle is not None
    # left-leg curves are the left-leg data
    left_rg = [ax for ax in axes if ax.get_title().startswith("RG") and "left" in ax.get_title()][0]
    np.testing.assert_array_equal(left_rg.get_lines()[0].get_ydata(), aux["rg"][:, 1, 0, 0])


def test_muscles_per_leg_with_titles(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    t = np.arange(40) * 0.01
    exc = np.tile(np.arange(18) / 18.0, (40, 1))
    plots.muscles(t, exc, exc, tmp_path / "m.png")
    (fig,) = figs
    axes = np.array(fig.axes).reshape(9, 2)
    assert axes[0, 0].get_title() == "right leg" and axes[0, 1].get_title() == "left leg"
    assert axes[7, 0].get_ylabel() == "soleus"
    np.testing.assert_array_equal(axes[7, 1].get_lines()[0].get_ydata(), exc[:, 9 + 7])    # soleus_l
    assert "[0-1]" in fig._suptitle.get_text() and axes[-1, 0].get_xlabel() == "time [s]"
