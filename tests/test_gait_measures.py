"""Robust gait measures (mjxgait issue 12) on synthetic gaits with known events."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.analysis.gait import costs as gait_costs
from mjxgait.analysis.gait.measures import GaitMeasures, gait_measures, measures_from_trajectory, reference_curves
from mjxgait.analysis.gait.summary import acceptance, gait_dict, leg_length_m, summarise_gait
from mjxgait.analysis.reference import load_default_reference, periodic_interp
from mjxgait.core.types import Trajectory

DT, T = 0.01, 1200
P, STANCE, V = 1.1, 0.60, 1.25            # stride [s], stance share, speed [m/s]
A, B = 1.207, 0.302                      # F(u) = A sin(pi u) + B sin(3 pi u): mean 2 F * 0.6 = 1 BW
REF = load_default_reference()
CURVES = reference_curves(REF)      # (4, 100) hip, knee, ankle [rad], vGRF [BW]


LEG_M = 0.883                            # gait2d's hip height, straight leg (test_leg_length_matches_model)


def stance_force(u):
    """Double-humped stance vGRF [BW] at stance fraction u in [0, 1)."""
    return A * np.sin(np.pi * u) + B * np.sin(3 * np.pi * u)


def synthetic(*, t0=0.137, stance=STANCE, scale=1.0, chatter=False, shift=0.0):
    """A walk with heel strikes of the right foot at t0 + k P (left half a stride later)."""
    t = DT * (1 + np.arange(T))
    phi = (t - t0) / P
    heel, toe, q = [], [], []
    for s, off in enumerate((0.0, 0.5)):
        ph = np.mod(phi - off, 1.0)
        u = ph / stance
        f = np.where(u < 1, stance_force(np.minimum(u, 1)), 0.0) * scale
        if chatter:
            tap = (ph >= 0.8) & (ph < 0.8 + 0.02 / P)                      # 20-ms taps in swing
            bounce = (ph >= 0.03 / P) & (ph < 0.05 / P)                   # 20-ms lift after touch-down
            f = np.where(tap, 0.3, np.where(bounce, 0.0, f))
        heel.append(np.where(u < 0.5, f, 0.0))
        toe.append(np.where(u < 0.5, 0.0, f))
        q.append(periodic_interp(CURVES[:3], ph + shift).T)                # (T, 3) hip, knee, ankle
    z = np.zeros((T, 18), np.float32)
    return Trajectory(
        t=t, joint_angle=np.concatenate(q, -1), excitation=z, activation=z,
        grf_heel=np.stack(heel, -1), grf_toe=np.stack(toe, -1),
        pelvis_pos=np.stack([V * t, 0.9 + 0 * t], -1), pelvis_vel=np.stack([V + 0 * t, 0 * t], -1),
        trunk_angle=np.deg2rad(5 + 2 * np.sin(2 * np.pi * phi)), muscle_force=z, muscle_power=z,
        alive=np.ones(T, bool))


CASES = {"clean": {}, "chatter": dict(chatter=True), "run": dict(stance=0.35),
         "harness": dict(scale=0.5), "shifted": dict(shift=0.2)}


def stack(trajs):
    tr = jax.tree_util.tree_map(lambda *x: np.stack(x).astype(np.float32 if x[0].dtype != bool else bool), *trajs)
    return tr._replace(t=tr.t[0])


@pytest.fixture(scope="module")
def batch():
    tr = stack([synthetic(**c) for c in CASES.values()])
    m = measures_from_trajectory(tr, CURVES, skip_s=0.5, leg_length=LEG_M)
    out = {}
    for b, name in enumerate(CASES):
        one = GaitMeasures(*(np.asarray(v)[b] for v in m))
        d = gait_dict(one, fell=False)
        d["acceptance"] = acceptance(d)
        out[name] = (one, d)
    return tr, m, out


def test_clean_walk_known_numbers(batch):
    _, _, out = batch
    m, d = out["clean"]
    assert d["period_s"] == pytest.approx(P, abs=DT)
    assert d["cadence_steps_min"] == pytest.approx(120 / P, abs=1.2)
    assert d["stride_length_m"] == pytest.approx(V * P, abs=0.02)
    assert d["speed_m_s"] == pytest.approx(V, abs=0.02)
    assert d["froude"] == pytest.approx(V ** 2 / (9.81 * LEG_M), rel=0.03)
    assert d["stance_fraction"] == pytest.approx([STANCE, STANCE], abs=0.015)
    assert d["double_support"] == pytest.approx(2 * STANCE - 1, abs=0.02)
    assert d["flight_fraction"] == 0.0
    assert d["step_asymmetry"] == pytest.approx(0.0, abs=0.02)     # left heel strike at half stride
    assert d["onsets_per_stride"] == [1.0, 1.0]
    assert d["foot_load_bw"] == pytest.approx(1.0, abs=0.02)
    assert d["harness_load_bw"] == pytest.approx(0.0, abs=0.02)
    assert d["heel_loading"] == pytest.approx([0.5, 0.5], abs=0.03)
    u = np.linspace(0, 1, 2001)
    f = stance_force(u)
    exp = [f[u <= 0.5].max(), f[(u >= 0.3) & (u <= 0.7)].min(), f[u >= 0.5].max()]
    assert d["grf_peaks_bw"] == pytest.approx(exp, abs=0.03)
    assert 0.6 < d["grf_trough_peak_ratio"][0] < 0.92
    # heel strikes where the force first exceeds the 0.05 BW on-threshold, <= 1 sample late
    hs = np.asarray(m.hs[0])
    got = DT * (1 + hs[hs < T])
    u_on = u[np.argmax(f > 0.05)]
    true = 0.137 + u_on * STANCE * P + P * np.arange(1, 11)
    true = true[true < T * DT]
    assert got.shape == true.shape and np.all((got - true > -1e-6) & (got - true <= DT + 1e-6))
    # joints equal the reference: aligned at heel strike they correlate ~1
    assert min(d["corr"]["hip"] + d["corr"]["knee"] + d["corr"]["ankle"]) > 0.98   # HS at the 0.05 BW crossing, ~1 sample late
    assert max(d["crms_deg"]["hip"] + d["crms_deg"]["knee"] + d["crms_deg"]["ankle"]) < 1.5
    flex = (-np.rad2deg(CURVES[1, :16])).max()
    assert d["knee_lr_flexion_deg"] == pytest.approx([flex, flex], abs=1.0)
    assert d["knee_limit_stance"] == [0.0, 0.0]
    assert d["trunk_lean_deg"]["mean"] == pytest.approx(5.0, abs=0.2)
    assert d["trunk_lean_deg"]["range"] == pytest.approx(4.0, abs=0.1)
    acc = d["acceptance"]
    assert acc["all_pass"], {k: v for k, v in acc.items() if k != "all_pass" and not v["pass"]}


def test_chatter_is_rejected_but_events_unchanged(batch):
    _, _, out = batch
    (mc, dc), (m, d) = out["clean"], out["chatter"]
    np.testing.assert_array_equal(np.asarray(m.hs), np.asarray(mc.hs))    # same heel strikes
    assert d["stance_fraction"] == pytest.approx(dc["stance_fraction"], abs=0.01)
    assert d["period_s"] == pytest.approx(dc["period_s"], abs=1e-6)
    assert min(d["onsets_per_stride"]) >= 2.9                             # touch + bounce + tap
    acc = d["acceptance"]
    assert not acc["onsets_per_stride"]["pass"] and not acc["all_pass"]
    assert acc["cadence"]["pass"] and acc["stance"]["pass"]


def test_running_gait_has_flight(batch):
    _, _, out = batch
    _, d = out["run"]
    assert d["flight_fraction"] == pytest.approx(2 * (0.5 - 0.35), abs=0.03)
    assert d["double_support"] == 0.0
    assert not d["acceptance"]["flight"]["pass"] and not d["acceptance"]["stance"]["pass"]


def test_harness_hung_gait_fails_foot_load(batch):
    _, _, out = batch
    _, d = out["harness"]
    assert d["foot_load_bw"] == pytest.approx(0.5, abs=0.02)
    assert d["harness_load_bw"] == pytest.approx(0.5, abs=0.02)
    assert not d["acceptance"]["foot_load"]["pass"]
    assert d["acceptance"]["stance"]["pass"]


def test_alignment_is_at_heel_strike_not_best_shift(batch):
    _, _, out = batch
    _, d = out["shifted"]                      # joint curves 20 % late: no shift search hides it
    assert max(d["corr"]["hip"]) < 0.5 and not d["acceptance"]["corr_hip"]["pass"]
    assert min(d["crms_deg"]["hip"]) > 8.0


def test_jit_and_vmap_match_single(batch):
    tr, m, _ = batch
    one = jax.tree_util.tree_map(lambda x: x[1:2], tr._replace(t=tr.t[None]))._replace(t=tr.t)
    m1 = measures_from_trajectory(one, CURVES, skip_s=0.5, leg_length=LEG_M)
    for a, b in zip(m1, m):
        np.testing.assert_allclose(np.asarray(a)[0], np.asarray(b)[1], rtol=1e-5, atol=1e-6)

    @jax.jit
    def score(heel, toe):                      # as an objective would use it inside its jit
        g = gait_measures(heel, toe, tr.joint_angle, tr.trunk_angle, tr.pelvis_pos, tr.alive,
                          jnp.asarray(CURVES), dt=DT, t_start=DT, skip_s=0.5)
        return g.onsets_per_stride.max(-1)
    s = np.asarray(score(jnp.asarray(tr.grf_heel), jnp.asarray(tr.grf_toe)))
    assert s.shape == (len(CASES),) and s[1] >= 2.9 and s[0] == 1.0


def test_no_stride_gives_nan_and_fails():
    tr = stack([synthetic()])
    tr = tr._replace(grf_heel=0 * tr.grf_heel, grf_toe=0 * tr.grf_toe + 1.0)   # always loaded
    d = summarise_gait(tr, CURVES, skip_s=0.5, leg_length=LEG_M, body_mass=74.53)
    assert d["period_s"] is None and d["n_strides"] == [0, 0]
    assert not d["acceptance"]["cadence"]["pass"] and not d["acceptance"]["all_pass"]


def test_a_run_shorter_than_a_swing_has_no_stride():
    """5 samples (a 0.05-s run) against the 0.2-s swing an onset needs: no heel strike, no
    crash (it failed to broadcast (5,) against (20,) before)."""
    from mjxgait.analysis.gait.events import foot_events
    f = jnp.asarray([0.0, 0.0, 0.5, 0.6, 0.6])
    ev = foot_events(f, jnp.ones(5, bool), 0.01, 3)
    assert np.asarray(ev["hs"]).tolist() == [5, 5, 5] and bool(np.asarray(ev["stance"])[-1])


def test_reference_phase_zero_is_heel_strike():
    g = CURVES[3]
    assert g[0] < 0.08 and np.all(g[-3:] < 0.05) and g[3] > 0.15 and g[6] > 0.4    # unloaded before 0, loading after
    assert 0.6 < REF.toe_off_frac < 0.7


def test_leg_length_matches_model():
    import mujoco
    from mjxgait.body.model import _resolve
    m = mujoco.MjModel.from_xml_path(str(_resolve("gait2d")))
    assert leg_length_m(m) == pytest.approx(LEG_M, abs=0.002)


def test_figures_written(batch, tmp_path):
    from mjxgait.output import plots_gait
    tr, _, out = batch
    one = tr._replace(**{k: np.asarray(v)[1] for k, v in tr._asdict().items() if k != "t" and v is not None})
    figs = plots_gait.gait_figures(one, out["chatter"][0], REF, tmp_path, skip_s=0.5)
    assert set(figs) == {"gait_grf", "gait_diagram"}
    assert all(p.is_file() and p.stat().st_size > 10_000 for p in figs.values())


def test_event_cost_terms_rank_human_like_first(batch):
    """gait_costs.event_terms (the objective's stance / hs_corr terms) on the same gaits:
    the clean walk scores best on both; chatter, running and a late joint pattern lose."""
    tr, _, _ = batch
    t = {k: np.asarray(v) for k, v in gait_costs.event_terms(tr, CURVES, skip_s=0.5, dt=DT).items()}
    clean, chat, run, harness, shifted = range(5)
    # stance 0.59, double support 0.18 at the 0.05-BW threshold: 0.02 + 0.04 from the targets
    assert t["stance"][clean] == pytest.approx(-0.057, abs=0.01) and t["hs_corr"][clean] > 0.95
    assert t["stance"][chat] < t["stance"][clean] - 0.1          # ~2 extra onsets per stride
    assert t["stance"][run] < t["stance"][clean] - 0.4           # flight, short stance
    assert t["hs_corr"][shifted] < t["hs_corr"][clean] - 0.1
    none = tr._replace(grf_heel=0 * tr.grf_heel, grf_toe=0 * tr.grf_toe)   # no strides at all
    t0 = gait_costs.event_terms(none, CURVES, skip_s=0.5, dt=DT)
    assert np.all(np.isfinite(np.asarray(t0["stance"]))) and np.all(np.asarray(t0["hs_corr"]) == -1.0)
