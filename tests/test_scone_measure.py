"""SCONE's gait objective (mjxgait.analysis.scone_measure) on synthetic inputs, against the
formulas of SCONE's sources (opensim-org/SCONE 02840feee25d4a243beb3977c35bb144e49b4f64,
src/sconelib/scone/measures/{GaitMeasure,EffortMeasure,DofMeasure,Measure}.cpp,
RangePenalty.h, core/Statistic.h). No jax, no model."""
import math

import numpy as np
import pytest

from mjxgait.analysis import scone_measure as sm
from mjxgait.body import metabolics as met

DT = 0.001
CFG = sm.SconeMeasureConfig()          # config.scone: min_velocity 1, 10 s, weights 100/0.1/0.1/0.01


def walker(speed, step_period=0.5, duration=10.0, fall_at=None, com_h=1.0):
    """A synthetic walker: COM and both toes move at ``speed``, the legs load alternately
    (right from t = 0, left from step_period), each for step_period; the COM drops to 0.5 of
    its height from ``fall_at`` on."""
    t = np.arange(0.0, duration + DT / 2, DT)
    x = speed * t
    com = np.column_stack([x, np.full_like(t, com_h)])
    if fall_at is not None:
        com[t >= fall_at, 1] = 0.5 * com_h
    toes = np.column_stack([x + 0.1, x + 0.1])
    phase = np.floor(t / step_period).astype(int) % 2
    load = np.column_stack([(phase == 0) * 1.0, (phase == 1) * 1.0])
    return t, com, toes, load


def test_gait_steady_fast_enough_is_zero():
    t, com, toes, load = walker(1.2, duration=9.9)
    g = sm.gait_measure(t, com, toes, load, sm.SconeMeasureConfig(max_duration=9.9))
    # a step at each new contact (every 0.5 s from 0.5 s; the first call only initialises
    # the contact state) and one at the end (9.9 s): 20 steps
    assert g["n_steps"] == 20
    assert g["steps"][0][0] == pytest.approx(0.5)
    assert g["result"] == pytest.approx(0.0, abs=1e-9)
    assert g["speed"] == pytest.approx(1.2, rel=1e-6)
    assert sm.weighted(g["result"], 100.0, 0.05) == 0.0           # below the threshold: 0


def test_gait_slow_walker_norm_vel():
    # v = 0.6 < min_velocity 1: penalty -0.4, norm_vel 0.6 on every step -> result 0.4
    t, com, toes, load = walker(0.6)
    g = sm.gait_measure(t, com, toes, load, CFG)
    assert g["result"] == pytest.approx(0.4, rel=1e-6)
    assert sm.weighted(g["result"], 100.0, 0.05) == pytest.approx(40.0, rel=1e-6)
    # initiation steps: start = clamp(n - 2, 0, 2) = 2; the first two steps are not counted
    assert g["start_step"] == 2


def test_gait_initiation_steps_excluded():
    # slow (0.2 m/s) for the first two steps (1 s), then 1.5 m/s: the slow steps do not count
    t, com, toes, load = walker(1.0)
    x = np.where(t < 1.0, 0.2 * t, 0.2 + 1.5 * (t - 1.0))
    com[:, 0] = x
    toes[:] = x[:, None] + 0.1
    g = sm.gait_measure(t, com, toes, load, CFG)
    assert g["result"] == pytest.approx(0.0, abs=1e-9)


def test_gait_termination_fills_the_remaining_time():
    # a fast walker whose COM drops below 0.85 of its initial height at 2.0 s: the run ends
    # there; T = counted steps (from the 3rd, t = 1.0 s on) + (10 - 2) s with norm_vel ... the
    # remaining time scores 0: result = 1 - S / T with S = 1.0 (steps 1.0..2.0 s at norm 1)
    t, com, toes, load = walker(1.2, fall_at=2.0)
    g = sm.gait_measure(t, com, toes, load, CFG)
    assert g["terminated"] and g["t_end"] == pytest.approx(2.0)
    # steps at 0.5, 1.0, 1.5 and the final one at 2.0 (the terminating sample ends it first)
    assert [round(s[0], 6) for s in g["steps"]] == [0.5, 1.0, 1.5, 2.0]
    start = g["start_step"]
    assert start == 2
    s_meas, s_time = 1.0, 1.0 + 8.0                # steps 3-4: 0.5 s each at norm_vel 1
    assert g["result"] == pytest.approx(1.0 - s_meas / s_time, rel=1e-6)


def test_gait_backwards_clamps_at_minus_one():
    t, com, toes, load = walker(-1.5)
    g = sm.gait_measure(t, com, toes, load, CFG)
    # v = -1.5: penalty -2.5, 1 - 2.5 = -1.5 -> clamped -1: result = 2
    assert g["result"] == pytest.approx(2.0, rel=1e-6)


def test_gait_distance_is_mean_of_two_smallest():
    t, com, toes, load = walker(1.0, duration=1.0)
    toes[:, 0] = com[:, 0] - 0.3          # one toe behind the COM, one ahead
    toes[:, 1] = com[:, 0] + 0.5
    g = sm.gait_measure(t, com, toes, load, sm.SconeMeasureConfig(max_duration=1.0))
    # two smallest: toe_r (x - 0.3) and COM x -> mean x - 0.15, which moves at 1 m/s
    assert g["speed"] == pytest.approx(1.0, rel=1e-6)


def test_effort_cot_and_min_distance():
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    p = np.full_like(t, 300.0)             # 300 W throughout
    e = sm.effort_measure(t, p, 1.2 * t, body_mass=75.1646)
    assert e["energy_j"] == pytest.approx(3000.0, rel=1e-9)
    assert e["result"] == pytest.approx(3000.0 / (75.1646 * 12.0), rel=1e-9)
    # less than min_distance (1 m) travelled: divided by 1 m
    e = sm.effort_measure(t, p, 0.05 * t, body_mass=75.1646)
    assert e["result"] == pytest.approx(3000.0 / 75.1646, rel=1e-9)


def test_wang2012_matches_scone_formula():
    # EffortMeasure::GetWang2012, one muscle, written out term by term
    fmax, lopt = 3000.0, 0.098
    mass = fmax / 0.25e6 * 1059.7 * lopt
    assert float(met.muscle_mass(np.float64(fmax), np.float64(lopt))) == pytest.approx(mass)
    for u, a, l, v, f, fact in [(0.3, 0.2, 0.8, -0.1, 900.0, 700.0), (0.9, 0.7, 1.2, 0.2, 2000.0, 1500.0),
                                (0.0, 0.01, 0.4, -0.3, 10.0, 5.0), (1.0, 1.0, 1.7, -0.05, 3000.0, 2800.0)]:
        r = 0.5
        fa = 40 * r * math.sin(math.pi / 2 * u) + 133 * (1 - r) * (1 - math.cos(math.pi / 2 * u))
        fm = 74 * r * math.sin(math.pi / 2 * a) + 111 * (1 - r) * (1 - math.cos(math.pi / 2 * a))
        g = 0.5 if l < 0.5 else l if l < 1.0 else -2 * l + 3 if l < 1.5 else 0.0
        es = 0.25 * f * -v if -v > 0 else 0.0
        ew = fact * -v if -v > 0 else 0.0
        want = mass * fa + mass * g * fm + es + ew
        assert float(met.wang2012(mass, u, a, l, v, f, fact)) == pytest.approx(want, rel=1e-12)
    assert met.WANG2012_BASAL_W_PER_KG == 1.51


def test_dof_limits_ankle_squared_degrees_and_knee_threshold():
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    n = len(t)
    ankle = np.column_stack([np.full(n, np.deg2rad(70.0)), np.full(n, np.deg2rad(-50.0))])
    # right knee 1 deg beyond the -5 deg limit at rest: |tau| = 2 N m < 5 -> weighted 0;
    # left knee 3 deg beyond: 6 N m >= 5 -> 0.01 * 6
    knee = np.column_stack([np.full(n, np.deg2rad(-4.0)), np.full(n, np.deg2rad(-2.0))])
    d = sm.dof_limits(t, ankle, knee, np.zeros((n, 2)), cfg=CFG)
    assert d["ankle_angle_r"] == pytest.approx(100.0, rel=1e-9)      # (70 - 60)^2 deg^2
    assert d["ankle_angle_l"] == pytest.approx(0.0, abs=1e-12)
    assert d["knee_angle_r"] == pytest.approx(2.0, rel=1e-9)
    assert d["knee_angle_l"] == pytest.approx(6.0, rel=1e-9)
    assert d["knee_angle_r.weighted"] == 0.0
    assert d["result"] == pytest.approx(0.1 * 100.0 + 0.01 * 6.0, rel=1e-9)


def test_knee_limit_torque_matches_opensim_rows():
    # tests/data/h0914_opensim.json's knee rows (models/README.md): -2 N m at -4 deg, -13.46 N m
    # at -4 deg moving +1 rad/s (opensim 4.6, CoordinateLimitForce KneeLimit_r)
    assert float(sm.knee_limit_torque(np.deg2rad(-4.0), 0.0)) == pytest.approx(-2.0, rel=1e-9)
    assert float(sm.knee_limit_torque(np.deg2rad(-4.0), 1.0)) == pytest.approx(-13.459, abs=2e-3)
    assert float(sm.knee_limit_torque(np.deg2rad(-60.0), 3.0)) == 0.0          # inside: none
    assert float(sm.knee_limit_torque(np.deg2rad(-121.0), 0.0)) == pytest.approx(2.0, rel=1e-9)


def test_statistic_average_is_trapezoid():
    assert sm.average([0.0, 1.0, 3.0], [0.0, 2.0, 2.0]) == pytest.approx((1.0 + 4.0) / 3.0)
    assert sm.average([1.0], [5.0]) == 5.0


def test_objective_total_is_weighted_sum():
    t, com, toes, load = walker(0.6)
    n = len(t)
    eff = np.full(n, 250.0)
    ankle = np.zeros((n, 2))
    knee = np.full((n, 2), -0.5)
    out = sm.scone_objective(t, com, toes, load, eff, ankle, knee, np.zeros((n, 2)), 75.1646, CFG)
    cot = 2500.0 / (75.1646 * 6.0)
    assert out["effort_cot"] == pytest.approx(cot, rel=1e-9)
    assert out["total"] == pytest.approx(100 * 0.4 + 0.1 * cot, rel=1e-6)
