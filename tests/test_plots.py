"""Figures carry names, titles and units: controller signals by CPG name and leg over a window
of a few cycles plus the mean cycle, muscles per leg, the vGRF figure from initial contact;
and no text of any figure is cut off at the figure's edge."""
import types

import matplotlib
import matplotlib.figure
import numpy as np
import pytest

from mjxgait.output import plots, plots_gait


def _capture(monkeypatch):
    """Collect the figures the functions save (after their layout ran), without writing."""
    figs = []

    def savefig(fig, *a, **k):
        fig.canvas.draw()
        fig._saved_tight = k.get("bbox_inches") == "tight"     # saved to fit its contents
        figs.append(fig)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    monkeypatch.setattr(plots.plt, "close", lambda fig=None: None)
    return figs


def _rhythm_aux(t, f_hz=1.0, freeze=None):
    """RG (sin / -sin), PF and MN (flexor half on while its RG is up) of 2 legs x 3 CPGs at
    ``f_hz``, the left leg in antiphase; ``freeze`` = (t0, t1): the RG stops in between."""
    ph = 2 * np.pi * f_hz * t
    if freeze is not None:
        a, b = freeze
        ph = np.where(t < a, ph, np.where(t < b, 2 * np.pi * f_hz * a, ph - 2 * np.pi * f_hz * (b - a)))
    rg = np.zeros((len(t), 2, 3, 2))
    for leg in range(2):
        for c in range(3):
            s = np.sin(ph - 0.3 * c + np.pi * leg)
            rg[:, leg, c] = np.stack([s, -s], -1)
    on = (rg > 0).astype(float)
    return {"rg": 25 * rg, "pf": on, "mn": on}


def _lines_x(ax):
    return np.concatenate([ln.get_xdata() for ln in ax.get_lines()])


def test_controller_signals_are_named_per_leg(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    t = np.arange(50) * 0.01
    aux = {k: np.random.default_rng(0).uniform(size=(50, 2, 3, 2)) for k in ("rg", "pf", "mn")}
    plots.controller_signals(t, aux, tmp_path / "c.png", ("hip", "knee", "ankle"))
    (fig,) = figs
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 6                                  # no rhythm in noise: 3 layers x 2 legs
    labels = {ln.get_label() for ax in axes for ln in ax.get_lines()}
    assert {"hip flexor", "knee extensor", "ankle flexor"} <= labels
    assert not any("[" in lab for lab in labels)                     # no rg[0]-style names
    titles = [ax.get_title() for ax in axes]
    assert any("RG" in s and "right leg" in s for s in titles) and any("MN" in s and "left leg" in s for s in titles)
    assert all(ax.get_ylabel() == "output [1]" for ax in axes)
    assert "whole run" in fig._suptitle.get_text()
    # left-leg curves are the left-leg data; one legend for the figure, none over the data
    left_rg = [ax for ax in axes if ax.get_title().startswith("RG") and "left" in ax.get_title()][0]
    np.testing.assert_array_equal(left_rg.get_lines()[0].get_ydata(), aux["rg"][:, 1, 0, 0])
    assert all(ax.get_legend() is None for ax in axes) and len(fig.legends) == 1


def test_controller_signals_show_a_window_of_cycles_and_the_mean_cycle(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    t = np.arange(1, 2001) * 0.01                                 # 20 s at 100 Hz, 1-Hz rhythm
    aux = _rhythm_aux(t)
    plots.controller_signals(t, aux, tmp_path / "c.png", ("hip", "knee", "ankle"))
    (fig,) = figs
    axes = np.array(fig.axes).reshape(3, 4)
    for ax in axes[:, :2].ravel():                                # time panels: the last 3 cycles
        x = _lines_x(ax)
        assert 2.9 < x.max() - x.min() < 3.1 and x.max() > 18.9, (x.min(), x.max())
    mean_rg_right = axes[0, 2]
    assert "mean cycle" in mean_rg_right.get_title() and mean_rg_right.get_xlim() == (0, 100)
    y = mean_rg_right.get_lines()[0].get_ydata()                  # hip flexor: 25 sin, from its onset
    u = np.linspace(0, 1, len(y))
    np.testing.assert_allclose(y, 25 * np.sin(2 * np.pi * u), atol=0.5)
    sup = fig._suptitle.get_text()
    assert "last 3 cycles" in sup and "of 17 cycles" in sup and "1.00 s" in sup, sup

    figs.clear()                     # a freeze (no rhythm for 4 s) is no cycle of the average
    plots.controller_signals(t, _rhythm_aux(t, freeze=(5.0, 9.0)), tmp_path / "c.png", ("hip", "knee", "ankle"))
    sup = figs[0]._suptitle.get_text()
    assert "of 12 cycles" in sup and "1.00 s" in sup, sup      # 2-3, 3-4 s and 9-10 ... 18-19 s


def test_controller_signals_window_can_be_chosen(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    t = np.arange(1, 2001) * 0.01
    plots.controller_signals(t, _rhythm_aux(t), tmp_path / "c.png", window=(4.0, 6.0))
    x = _lines_x(figs[0].axes[0])
    assert x.min() == pytest.approx(4.0) and x.max() == pytest.approx(6.0)
    assert plots.controller_signals(t, {"theta_mlr": t}, tmp_path / "none.png") is None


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


def _gait_measures(ref, heel_loading):
    i = ref.index("grf.vertical_r")
    cyc = np.zeros((2, 4, ref.mean.shape[1]))
    cyc[:, 3] = ref.mean[i]
    g = np.tile(np.interp(np.linspace(0, 0.6, 51), np.asarray(ref.phase), ref.mean[i]), (2, 1))
    return types.SimpleNamespace(cycle=cyc, grf_stance=g, grf_peaks_bw=np.array([[1.1, 0.7, 1.0]] * 2),
                                 heel_loading=np.asarray(heel_loading, float))


def test_vgrf_figure_says_initial_contact_and_whether_the_heel_carries_load(monkeypatch, tmp_path):
    from mjxgait.analysis.reference import load_default_reference
    figs = _capture(monkeypatch)
    ref = load_default_reference()
    plots_gait.grf_vs_reference(_gait_measures(ref, [0.0, 0.0]), ref, tmp_path / "g.png")
    fig = figs[-1]
    text = " ".join(t.get_text() for t in fig.findobj(matplotlib.text.Text))
    assert "heel strike" not in text.replace("human reference at heel strike", "")
    assert "initial contact" in fig.axes[0].get_xlabel() and "initial contact" in fig.axes[1].get_xlabel()
    assert "never carries load" in fig._suptitle.get_text()
    plots_gait.grf_vs_reference(_gait_measures(ref, [0.62, 0.6]), ref, tmp_path / "g.png")
    assert "62 % / 60 %" in figs[-1]._suptitle.get_text()
    plots_gait.grf_vs_reference(_gait_measures(ref, [0.003, 0.0]), ref, tmp_path / "g.png")   # briefly
    assert "0.3 % / 0 %" in figs[-1]._suptitle.get_text() and "never" not in figs[-1]._suptitle.get_text()


def _all_figures(tmp_path):
    """Every figure of plots / plots_gait / plots_sensitivity on small synthetic data."""
    from mjxgait.analysis.reference import load_default_reference
    from mjxgait.output import plots_sensitivity
    rng = np.random.default_rng(1)
    t = np.arange(1, 1201) * 0.01
    T = len(t)
    ref = load_default_reference()
    alive = np.ones(T, bool)
    cols = ["generation", "best_so_far", "best", "mean"]
    hist = np.stack([np.arange(6), np.linspace(0, 1, 6), np.linspace(0, 1, 6), np.linspace(-1, 0.5, 6)], 1)
    plots.score_history(hist, cols, tmp_path / "s.png")
    plots.joint_angles(t, 0.3 * np.sin(2 * np.pi * t)[:, None] * np.ones(6), alive, ref, 1.1, 0.1, tmp_path / "j.png")
    grf = np.abs(rng.normal(size=(T, 2)))
    plots.ground_forces(t, grf, grf, tmp_path / "f.png")
    segs = [dict(t0=0.0, t1=6.0, sigma_s=75.0, mean_speed_settled_m_s=1.0, settle_s=3.0, f_rg_hz=0.6, f_eq51_hz=0.61,
                 f_hip_hz=0.6),
            dict(t0=6.0, t1=12.0, sigma_s=21.0, mean_speed_settled_m_s=0.5, settle_s=3.0, f_rg_hz=0.3, f_eq51_hz=0.3,
                 f_hip_hz=0.3)]
    plots.pelvis(t, np.stack([t, 0.9 + 0 * t], 1), np.stack([1 + 0 * t, 0 * t], 1), tmp_path / "p.png", segments=segs)
    plots.muscles(t, rng.uniform(size=(T, 18)), rng.uniform(size=(T, 18)), tmp_path / "m.png")
    aux = _rhythm_aux(t)
    plots.controller_signals(t, aux, tmp_path / "c.png", ("hip", "knee", "ankle"))
    rg = aux["rg"][:, 0, 0]
    plots.phase_diagrams(t, np.sin(t), np.cos(t), rg[:, 0], rg[:, 1], alive, tmp_path / "ph.png", marks=[6.0])
    plots.segment_frequencies(t, np.where(t < 6, 75.0, 21.0), np.arange(1, 12.0), segs, tmp_path / "sf.png")
    plots_gait.grf_vs_reference(_gait_measures(ref, [0.0, 0.0]), ref, tmp_path / "g.png")
    plots_gait.gait_diagram(t, grf, grf, alive, tmp_path / "d.png", skip_s=1.0)
    plots_sensitivity.heatmap(["hip.a", "hip.b", "rg.sigma_s"], ["speed", "cadence"], ["m/s", "1/min"],
                              rng.normal(size=(3, 2)), np.ones((3, 2), bool), tmp_path / "h.png", title="map")


def test_no_text_is_cut_off_at_the_figure_edge(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    _all_figures(tmp_path)
    assert len(figs) == 11
    for fig in figs:
        if fig._saved_tight:
            continue
        tb = fig.get_tightbbox(fig.canvas.get_renderer())     # [inch] everything drawn
        w, h = fig.get_size_inches()
        assert tb.x0 >= -0.01 and tb.y0 >= -0.01 and tb.x1 <= w + 0.01 and tb.y1 <= h + 0.01, (
            [t.get_text() for t in fig.findobj(matplotlib.text.Text) if t.get_text()][:6], tb, (w, h))
