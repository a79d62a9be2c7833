"""The gait-lab fidelity measures (mjxgait.analysis.gait.fidelity) on hand-built strides."""
import numpy as np

from mjxgait.analysis.gait.fidelity import fidelity_measures
from mjxgait.core.types import Trajectory

DT, T = 0.01, 300


def _traj(heel_first=True, knee_hs=-0.1, df=0.2, act=0.1, sat_muscle=None, power=250.0):
    t = DT * (1 + np.arange(T))
    q = np.zeros((T, 6))
    q[:, [2, 5]] = -0.1                          # plantarflexed between the marked samples
    heel, toe = np.zeros((T, 2)), np.zeros((T, 2))
    hs = np.array([[10, 110, 210, T, T], [60, 160, 260, T, T]])
    to = np.array([[70, 170, 270, T, T], [120, 220, T, T, T]])
    for s in range(2):
        for i0, it in zip(hs[s], to[s]):
            if i0 >= T:
                continue
            it = min(it, T)
            q[i0, 1 + 3 * s] = knee_hs
            q[i0 + 5:i0 + 6, 2 + 3 * s] = df
            (heel if heel_first else toe)[i0:it, s] = 0.5
            (toe if heel_first else heel)[i0 + 3:it, s] = 0.5
    a = np.full((T, 18), act)
    if sat_muscle is not None:
        a[::5, sat_muscle] = 1.0                # 20 % of samples saturated
    z = np.zeros((T, 2))
    tr = Trajectory(t=t, joint_angle=q, excitation=a, activation=a, grf_heel=heel, grf_toe=toe,
                    pelvis_pos=np.stack([1.2 * t, 0.9 + 0 * t], -1), pelvis_vel=z, trunk_angle=0 * t,
                    muscle_force=np.zeros((T, 18)), muscle_power=np.zeros((T, 18)),
                    alive=np.ones(T, bool), metabolic_energy=power * t)
    return tr, hs, to


def test_human_like_strides():
    tr, hs, to = _traj()
    m = fidelity_measures(tr, hs, to, skip_s=0.0, body_mass=75.0)
    np.testing.assert_allclose(m["knee_hs_flexion_deg"], [np.rad2deg(0.1)] * 2, atol=0.01)
    assert m["heel_first_share"] == [1.0, 1.0]
    np.testing.assert_allclose(m["ankle_df_stance_peak_deg"], [np.rad2deg(0.2)] * 2, atol=0.01)
    assert abs(m["mean_activation"] - 0.1) < 1e-6 and m["saturated_share"] == 0.0
    np.testing.assert_allclose(m["metabolic_power_w_kg"], 250 / 75, rtol=1e-3)
    np.testing.assert_allclose(m["cost_of_transport_j_kg_m"], 250 / (75 * 1.2), rtol=1e-3)


def test_forefoot_crouch_saturation_show():
    tr, hs, to = _traj(heel_first=False, knee_hs=-0.55, df=-0.05, sat_muscle=3)
    m = fidelity_measures(tr, hs, to, skip_s=0.0, body_mass=75.0)
    assert m["heel_first_share"] == [0.0, 0.0]
    assert min(m["knee_hs_flexion_deg"]) > 30 and max(m["ankle_df_stance_peak_deg"]) < 0
    assert m["saturated_muscle"] == "iliopsoas_r" and 0.15 < m["saturated_share"] < 0.25


def test_no_stride_gives_none():
    tr, hs, to = _traj()
    none = np.full_like(hs, T)
    m = fidelity_measures(tr, none, none, skip_s=0.0, body_mass=75.0)
    assert m["knee_hs_flexion_deg"] == [None, None] and m["cost_of_transport_j_kg_m"] is None
