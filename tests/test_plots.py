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
    plots.plt.close("all")                      # those an earlier test kept open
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
    tw, q, act, hs, _ = _periodic_walk()
    strides = plots_gait.stride_windows(tw, hs)
    plots_gait.joint_angles_per_cycle(tw, q, strides, ref, tmp_path / "jc.png")
    plots_gait.muscles_per_cycle(tw, act, act, strides, ref, tmp_path / "mc.png")
    plots_sensitivity.heatmap(["hip.a", "hip.b", "rg.sigma_s"], ["speed", "cadence"], ["m/s", "1/min"],
                              rng.normal(size=(3, 2)), np.ones((3, 2), bool), tmp_path / "h.png", title="map")


def test_no_text_is_cut_off_at_the_figure_edge(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    _all_figures(tmp_path)
    assert len(figs) == 13
    for fig in figs:
        if fig._saved_tight:
            continue
        tb = fig.get_tightbbox(fig.canvas.get_renderer())     # [inch] everything drawn
        w, h = fig.get_size_inches()
        assert tb.x0 >= -0.01 and tb.y0 >= -0.01 and tb.x1 <= w + 0.01 and tb.y1 <= h + 0.01, (
            [t.get_text() for t in fig.findobj(matplotlib.text.Text) if t.get_text()][:6], tb, (w, h))


def _line(ax, label_part):
    (ln,) = [ln for ln in ax.get_lines() if label_part in ln.get_label()]
    return ln


def test_vgrf_figure_shows_both_feet_of_a_symmetric_gait(monkeypatch, tmp_path):
    """Identical right and left curves: the left one is drawn dashed and narrower over the
    wider solid right one, and the legend says which is which."""
    from mjxgait.analysis.reference import load_default_reference
    figs = _capture(monkeypatch)
    ref = load_default_reference()
    plots_gait.grf_vs_reference(_gait_measures(ref, [0.5, 0.5]), ref, tmp_path / "g.png")
    for ax in figs[-1].axes:
        r, lf = _line(ax, "sim right"), _line(ax, "sim left")
        np.testing.assert_array_equal(r.get_ydata(), lf.get_ydata())          # they coincide
        assert r.get_linestyle() == "-" and lf.get_linestyle() == "--"
        assert r.get_linewidth() > lf.get_linewidth() and lf.get_zorder() > r.get_zorder()
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("solid" in x and "right" in x for x in labels)
        assert any("dashed" in x and "left" in x for x in labels)


def test_vgrf_figure_says_when_no_stride_is_complete(monkeypatch, tmp_path):
    from mjxgait.analysis.reference import load_default_reference
    figs = _capture(monkeypatch)
    ref = load_default_reference()
    m = _gait_measures(ref, [np.nan, np.nan])
    m.cycle[:], m.grf_stance[:], m.grf_peaks_bw[:] = np.nan, np.nan, np.nan      # a 2-s run: no stride
    m.n_strides = np.array([0, 0])
    plots_gait.grf_vs_reference(m, ref, tmp_path / "g.png")
    notes = [t for ax in figs[-1].axes for t in ax.texts if t.get_gid() == "no_stride"]
    assert len(notes) == 2 and all("no complete right or left stride" in t.get_text() for t in notes)
    m.n_strides = np.array([3, 0])
    plots_gait.grf_vs_reference(m, ref, tmp_path / "g.png")
    assert "no complete left stride" in figs[-1].axes[0].texts[0].get_text()
    plots_gait.grf_vs_reference(_gait_measures(ref, [0.5, 0.5]), ref, tmp_path / "g.png")
    assert not [t for ax in figs[-1].axes for t in ax.texts if t.get_gid() == "no_stride"]


def test_gait_diagram_legend_names_both_feet_loaded(monkeypatch, tmp_path):
    figs = _capture(monkeypatch)
    t = np.arange(1, 301) * 0.01
    f = np.stack([np.sin(2 * np.pi * t) > 0, np.sin(2 * np.pi * t) < 0], 1).astype(float)
    plots_gait.gait_diagram(t, f, 0 * f, np.ones(len(t), bool), tmp_path / "d.png")
    labels = [x.get_text() for x in figs[-1].axes[0].get_legend().get_texts()]
    for side in ("right", "left"):
        assert f"{side} stance" in labels and any(x.startswith(f"{side} loaded") for x in labels), labels


def _periodic_walk(period=1.0, dt=0.01, n_cycles=5, start=0.1):
    """Joint angles and muscle activations that repeat exactly every ``period`` [s] after the
    right initial contacts at start + k period (the left half a cycle later), and those
    contacts as GaitMeasures.hs (sample indices, T = none): -> t, q (T, 6), act (T, 18), hs,
    truth(u) -> (q_right (101, 3), q_left, act_right (101, 9)) over u = 0..1 of the cycle."""
    T = int(round((start + n_cycles * period) / dt)) + 5
    t = np.arange(T) * dt
    ph_r = (t - start) / period
    shapes = lambda ph: np.stack([0.4 * np.sin(2 * np.pi * ph) + 0.1, -0.5 * (1 - np.cos(2 * np.pi * ph)),  # noqa: E731
                                  0.2 * np.sin(4 * np.pi * ph)], -1)
    left = lambda ph: 0.9 * shapes(ph) - 0.05                           # noqa: E731 - the left leg differs
    musc = lambda ph: 0.5 + 0.4 * np.cos(2 * np.pi * (ph[:, None] - np.arange(9) / 9))   # noqa: E731
    q = np.concatenate([shapes(ph_r), left(ph_r - 0.5)], -1)
    act = np.concatenate([musc(ph_r), 0.5 * musc(ph_r - 0.5)], -1)
    k = 12
    hs = np.full((2, k), T)
    r = np.rint((start + period * np.arange(n_cycles + 1)) / dt).astype(int)
    lf = np.rint((start + period * (0.5 + np.arange(n_cycles))) / dt).astype(int)
    hs[0, :len(r)], hs[1, :len(lf)] = r, lf
    u = np.linspace(0, 1, 101)
    return t, q, act, hs, lambda: (shapes(u), left(u), musc(u))


def test_stride_windows_are_consecutive_initial_contacts_after_the_skip():
    t, q, act, hs, _ = _periodic_walk()
    right, left = plots_gait.stride_windows(t, hs)
    assert len(right) == 5 and len(left) == 4
    np.testing.assert_allclose(right[0], (0.1, 1.1))
    np.testing.assert_allclose(left[0], (0.6, 1.6))
    right, left = plots_gait.stride_windows(t, hs, skip_s=1.0)
    assert len(right) == 4 and len(left) == 3
    assert right[0][0] == pytest.approx(1.1) and left[0][0] == pytest.approx(1.6)


def test_joint_angles_per_cycle_mean_is_the_known_cycle(monkeypatch, tmp_path):
    """Ground truth: a trajectory that repeats exactly each stride has the repeating cycle as
    its per-cycle mean (each leg from its own initial contact) and no spread."""
    from mjxgait.analysis.reference import load_default_reference
    figs = _capture(monkeypatch)
    t, q, act, hs, truth = _periodic_walk()
    ref = load_default_reference()
    plots_gait.joint_angles_per_cycle(t, q, plots_gait.stride_windows(t, hs), ref, tmp_path / "j.png")
    qr, ql, _ = truth()
    axes = figs[-1].axes
    assert [ax.get_title() for ax in axes] == ["hip", "knee", "ankle"]
    for j, ax in enumerate(axes):
        lines = {ln.get_gid(): ln for ln in ax.get_lines()}
        np.testing.assert_allclose(lines["mean_right"].get_xdata(), np.linspace(0, 100, 101))
        np.testing.assert_allclose(lines["mean_right"].get_ydata(), np.degrees(qr[:, j]), atol=1e-9)
        np.testing.assert_allclose(lines["mean_left"].get_ydata(), np.degrees(ql[:, j]), atol=1e-9)
        assert "%" in ax.get_xlabel() and "initial contact" in ax.get_xlabel()
        band = ax.collections[0].get_paths()[0].vertices[:, 1]           # the human mean ± SD
        k = ref.index(("hip_r", "knee_r", "ankle_r")[j])
        assert band.max() == pytest.approx(np.degrees(np.max(ref.mean[k] + ref.std[k])), rel=1e-5)
    labels = [x.get_text() for x in axes[0].get_legend().get_texts()]
    assert "human mean ± SD" in labels and any("5 strides" in x and "right" in x for x in labels)
    assert not [x for ax in axes for x in ax.texts if x.get_gid() == "no_stride"]


def test_muscles_per_cycle_mean_and_the_human_emg_timing(monkeypatch, tmp_path):
    from mjxgait.analysis.reference import load_default_reference
    from mjxgait.core.types import MUSCLES_PER_LEG
    figs = _capture(monkeypatch)
    t, q, act, hs, truth = _periodic_walk()
    ref = load_default_reference()
    plots_gait.muscles_per_cycle(t, act, act, plots_gait.stride_windows(t, hs), ref, tmp_path / "m.png")
    _, _, ar = truth()
    axes = np.array(figs[-1].axes).reshape(9, 2)
    for i, mus in enumerate(MUSCLES_PER_LEG):
        for leg, side in enumerate(("right", "left")):
            ax = axes[i, leg]
            mean = {ln.get_gid(): ln for ln in ax.get_lines()}[f"mean_{side}"]
            np.testing.assert_allclose(mean.get_ydata(), (1.0, 0.5)[leg] * ar[:, i], atol=1e-9)
            on = [c for c in ax.collections if c.get_gid() == "emg_on"]
            assert len(on) == (f"emg.{mus}_r" in ref.signal_names)
    assert axes[0, 0].get_title() == "right leg (5 strides)" and "initial contact" in axes[-1, 1].get_xlabel()


def test_emg_on_intervals_of_an_envelope():
    env = np.array([0.0, 0.1, 0.5, 1.0, 0.4, 0.1, 0.0, 0.0, 0.35, 0.2])      # 10 % a sample
    np.testing.assert_allclose(plots_gait.emg_on_intervals(env, 0.3), [(20, 30), (80, 10)])
    np.testing.assert_allclose(plots_gait.emg_on_intervals(np.roll(env, -3), 0.5), [(0, 10), (90, 10)])


def test_per_cycle_figures_say_when_no_stride_is_complete(monkeypatch, tmp_path):
    from mjxgait.analysis.reference import load_default_reference
    figs = _capture(monkeypatch)
    t, q, act, hs, _ = _periodic_walk(n_cycles=1)
    hs[:, 1:] = len(t)                                         # one contact per foot: no stride
    ref = load_default_reference()
    strides = plots_gait.stride_windows(t, hs)
    assert strides == [[], []]
    plots_gait.joint_angles_per_cycle(t, q, strides, ref, tmp_path / "j.png")
    plots_gait.muscles_per_cycle(t, act, act, strides, ref, tmp_path / "m.png")
    j, m = figs[-2:]
    assert len([x for ax in j.axes for x in ax.texts if x.get_gid() == "no_stride"]) == 3
    assert [x for x in m.texts if x.get_gid() == "no_stride"]
    assert not [ln for ax in j.axes for ln in ax.get_lines() if (ln.get_gid() or "").startswith("mean_")]
