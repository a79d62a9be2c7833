"""The thesis's §4.1 event rule (mjxgait.analysis.gait.thesis_cycle) on a synthetic gait with
known event timings, and its step asymmetry against the one event system's."""
import jax
import numpy as np
import pytest

from mjxgait.analysis.gait import thesis_cycle as tc
from mjxgait.analysis.gait.measures import measures_from_trajectory, reference_curves
from mjxgait.analysis.gait.ops import first_k
from mjxgait.analysis.reference import load_default_reference
from mjxgait.body.model import body_facts
from mjxgait.core.types import Trajectory

LEGS = dict(thigh=body_facts("gait2d").thigh, shank=body_facts("gait2d").shank)       # gait2d: 0.396, 0.430 m

DT = 0.01
T = 800
# true event phases of the synthetic cycle (right leg leads, §4.1 order)
A_HIP, KNEE = 0.4, 0.25
TV_PH = 0.75 + np.arcsin(KNEE / A_HIP) / (2 * np.pi)
TRUE = {"IC": 0.0, "OTO": 0.12, "FA2": 0.25, "HR": 0.30, "OTV": TV_PH - 0.5, "OIC": 0.5,
        "TO": 0.62, "FA": 0.75, "OHR": 0.80, "TV": TV_PH}


def leg(phi):
    """Forces of one leg at cycle phase phi (own IC at 0): heel [0, .30), toe [.05, .62)."""
    phi = np.mod(phi, 1.0)
    return 0.6 * (phi < 0.30), 0.7 * ((phi >= 0.05) & (phi < 0.62))


def synthetic(period=1.07, t0=0.23, speed=1.25, fall_at=None):
    t = DT * (1 + np.arange(T))                  # Trajectory convention: first sample at dt
    phi = (t - t0) / period
    hr, tr = leg(phi)
    hl, tl = leg(phi - 0.5)
    hip_r = A_HIP * np.sin(2 * np.pi * (phi - 0.75))    # rises through 0 at phase 0.75 (FA)
    hip_l = A_HIP * np.sin(2 * np.pi * (phi - 0.25))
    ja = np.stack([hip_r, -KNEE + 0 * t, 0 * t, hip_l, -KNEE + 0 * t, 0 * t], -1)
    alive = np.ones(T, bool) if fall_at is None else t < fall_at
    z = np.zeros((T, 18), np.float32)
    return Trajectory(
        t=t, joint_angle=ja, excitation=z, activation=z,
        grf_heel=np.stack([hr, hl], -1), grf_toe=np.stack([tr, tl], -1),
        pelvis_pos=np.stack([speed * t, 0.9 + 0 * t], -1), pelvis_vel=np.stack([speed + 0 * t, 0 * t], -1),
        trunk_angle=0 * t, muscle_force=z, muscle_power=z, alive=alive)


def stack(trajs):
    return jax.tree_util.tree_map(lambda *x: np.stack(x).astype(np.float32 if x[0].dtype != bool else bool), *trajs)


CASES = [dict(period=1.07, t0=0.23), dict(period=1.31, t0=0.9), dict(period=0.93, t0=0.05, fall_at=5.0)]


@pytest.fixture(scope="module")
def analysed():
    tr = stack([synthetic(**c) for c in CASES])
    tr = tr._replace(t=tr.t[0])
    ev, gp = tc.analyse_thesis_cycle(tr, skip_s=0.5, dt=DT, t_start=DT, **LEGS)
    return tr, ev, gp


def true_times(name, period, t0, fall_at=None):
    ts = t0 + period * (TRUE[name] + np.arange(-2, 12))
    ts = ts[(ts > DT) & (ts <= T * DT)]
    if fall_at is not None:
        ts = ts[ts < fall_at]
    return ts


def test_events_within_one_sample(analysed):
    _, ev, _ = analysed
    assert ev.index.shape == (3, 10, 32)
    for b, c in enumerate(CASES):
        for k, name in enumerate(tc.EVENT_NAMES):
            got = np.asarray(ev.time[b, k])[np.asarray(ev.valid[b, k])]
            exp = true_times(name, **c)
            exp = exp[exp > DT + 1e-9]                   # before the first sample: unseen
            assert got.size == exp.size, (b, name, got, exp)
            assert np.all(got - exp >= -1e-6) and np.all(got - exp <= DT + 1e-6), (b, name, got - exp)


def test_gait_parameters(analysed):
    _, _, gp = analysed
    for b, c in enumerate(CASES):
        P = c["period"]
        assert abs(float(gp.period_s[b]) - P) < DT
        assert abs(float(gp.stride_length_m[b]) - 1.25 * P) < 1.25 * DT * 1.01
        assert abs(float(gp.speed_m_s[b]) - 1.25) < 0.03
        assert abs(float(gp.cadence_steps_min[b]) - 120 / P) < 1.5
        # double support: IC..OTO and OIC..TO = 2 x 0.12 of the cycle
        assert abs(float(gp.double_support[b]) - 0.24) < 0.02
        assert float(gp.step_asymmetry[b]) < 2 * DT / P
        np.testing.assert_allclose(np.asarray(gp.event_phase[b]),
                                   [TRUE[n] for n in tc.EVENT_NAMES], atol=DT / P + 1e-3)
    assert np.isinf(gp.fall_time_s[0]) and abs(float(gp.fall_time_s[2]) - 5.0) <= DT
    assert abs(float(gp.distance_m[2]) - 1.25 * (5.0 - 2 * DT)) < 0.02
    assert abs(float(gp.distance_m[0]) - 1.25 * (T - 1) * DT) < 1e-3


def test_asymmetric_gait_detected():
    tr = synthetic()
    t = tr.t
    hl, tl = leg((t - 0.23) / 1.07 - 0.40)       # left IC at 40 % instead of 50 %
    tr = tr._replace(grf_heel=np.stack([tr.grf_heel[:, 0], hl], -1), grf_toe=np.stack([tr.grf_toe[:, 0], tl], -1))
    b = stack([tr])._replace(t=t)
    _, gp = tc.analyse_thesis_cycle(b, skip_s=0.5, **LEGS)
    assert abs(float(gp.step_asymmetry[0]) - 0.2) < 0.03
    assert abs(float(gp.event_phase[0, 5]) - 0.40) < 0.02


def test_step_asymmetry_of_both_event_systems_agree():
    """The reported step asymmetry (chatter-proof heel strikes, gait.measures) reads the same
    0 and 0.2 as the thesis rule on clean contacts."""
    sym = synthetic()
    t = sym.t
    hl, tl = leg((t - 0.23) / 1.07 - 0.40)
    asym = sym._replace(grf_heel=np.stack([sym.grf_heel[:, 0], hl], -1),
                        grf_toe=np.stack([sym.grf_toe[:, 0], tl], -1))
    b = stack([sym, asym])._replace(t=t)
    _, gp = tc.analyse_thesis_cycle(b, skip_s=0.5, **LEGS)
    m = measures_from_trajectory(b, reference_curves(load_default_reference()), skip_s=0.5)
    np.testing.assert_allclose(np.asarray(m.step_asymmetry), [0.0, 0.2], atol=0.02)
    np.testing.assert_allclose(np.asarray(m.step_asymmetry), np.asarray(gp.step_asymmetry), atol=0.02)


def test_no_gait_gives_nan_not_crash():
    tr = synthetic()
    z = np.zeros_like(tr.grf_heel)
    b = stack([tr._replace(grf_heel=z, grf_toe=z)])._replace(t=tr.t)
    ev, gp = tc.analyse_thesis_cycle(b, **LEGS)
    assert int(gp.n_strides[0]) == 0 and np.isnan(gp.period_s[0])
    assert not np.any(np.asarray(ev.valid[0, [0, 1, 3, 5, 6, 8]]))


def test_first_k():
    e = np.zeros(20, bool)
    e[[3, 7, 8, 15]] = True
    np.testing.assert_array_equal(first_k(e, 3), [3, 7, 8])
    np.testing.assert_array_equal(first_k(e, 6), [3, 7, 8, 15, 20, 20])


def test_debounce_removes_chatter(analysed):
    tr0, ev0, _ = analysed
    tr = tr0._replace(grf_heel=np.array(tr0.grf_heel), grf_toe=np.array(tr0.grf_toe))
    rng = np.random.default_rng(0)
    for b in range(3):                       # 1-sample drop-outs in stance, 1-sample blips in swing
        on = (tr.grf_heel[b] + tr.grf_toe[b]) > 0.02
        for s in range(2):
            idx = np.nonzero(on[:, s])[0]
            drop = rng.choice(idx[(idx > 0) & (idx < T - 1)][::10], 15, replace=False)   # isolated gaps
            drop = drop[on[drop - 1, s] & on[drop + 1, s]]
            tr.grf_heel[b, drop, s] = tr.grf_toe[b, drop, s] = 0.0
            far = np.convolve(on[:, s].astype(float), np.ones(13), "same") == 0   # >= 6 samples from stance
            off = np.nonzero(far)[0][::10]                                       # isolated blips
            tr.grf_toe[b, rng.choice(off, 5, replace=False), s] = 0.5
    ev_raw, _ = tc.analyse_thesis_cycle(tr, skip_s=0.5, dt=DT, t_start=DT, **LEGS)
    assert np.any(np.asarray(ev_raw.count[:, 0]) > np.asarray(ev0.count[:, 0]))   # chatter -> spurious ICs
    ev, _ = tc.analyse_thesis_cycle(tr, skip_s=0.5, dt=DT, t_start=DT, debounce_s=0.05, **LEGS)
    for k in (0, 1, 5, 6):                                                     # IC, OTO, OIC, TO
        np.testing.assert_array_equal(np.asarray(ev.index[:, k]), np.asarray(ev0.index[:, k]))
