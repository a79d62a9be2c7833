"""Sensitivity estimators and smooth measures (issue 16 item 3) on analytic cases: no
simulator, milliseconds each. The simulator checks are in test_sensitivity_cli.py."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.analysis import sensitivity as S
from mjxgait.analysis.smooth_measures import MEASURES, phase_frequency, smooth_measures
from mjxgait.core.types import Trajectory

THETA = np.array([0.3, -1.2, 2.0], np.float32)
SCALE = np.array([2.0, 4.0, 10.0], np.float32)


def quad(th):
    """(B, 3) -> (B, 2): a smooth map with known Jacobian."""
    a, b, c = th[:, 0], th[:, 1], th[:, 2]
    return jnp.stack([jnp.sin(a) * b + 0.1 * c ** 2, a * c + 3.0 * b], -1)


def quad_jac(th):
    a, b, c = th
    return np.array([[np.cos(a) * b, c], [np.sin(a), 3.0], [0.2 * c, a]])   # (D=3, M=2)


def test_fwd_unsmoothed_is_the_exact_jacobian_and_fd_agrees():
    r = S.fwd_sensitivity(quad, THETA, SCALE, [0, 1, 2], sigma=0.0, seeds=3, batch=4,
                          extra_points=S.fd_points(THETA, SCALE, [0, 2], 1e-3))
    np.testing.assert_allclose(r.mean, quad_jac(THETA), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(r.at_point, quad_jac(THETA), rtol=1e-5, atol=1e-6)
    assert np.all(r.std == 0) and np.all(r.n_ok == 3) and r.estimator == "fwd"
    np.testing.assert_allclose(r.value, np.asarray(quad(THETA[None])[0]), rtol=1e-6)
    fd = S.fd_derivative(r.extra, SCALE, [0, 2], 1e-3)
    np.testing.assert_allclose(fd, quad_jac(THETA)[[0, 2]], rtol=2e-2, atol=2e-3)


def test_fwd_smoothed_seeds_scatter_around_the_derivative():
    r = S.fwd_sensitivity(quad, THETA, SCALE, [0, 1, 2], sigma=0.05, seeds=16, batch=8,
                          key=jax.random.PRNGKey(3))
    assert r.std[0, 0] > 0 and r.std[1, 1] == 0           # d(3 b)/db = 3 everywhere
    err = np.abs(r.mean - quad_jac(THETA))
    assert np.all(err <= 4 * r.se + 1e-6), (err, r.se)
    np.testing.assert_allclose(r.at_point, quad_jac(THETA), rtol=1e-5, atol=1e-6)
    assert r.evaluations == 2 * 3 * 16 + 3


def test_es_linear_is_unbiased_with_honest_error_bars():
    A = np.array([[1.0, -2.0, 0.5], [0.0, 4.0, -1.0]], np.float32)       # (M, n)
    f = jax.jit(lambda th: th @ A.T)
    r = S.es_sensitivity(f, THETA, SCALE, [0, 1, 2], sigma=0.02, pairs=400, seeds=6, batch=512,
                         key=jax.random.PRNGKey(1))
    err = np.abs(r.mean - A.T)
    assert np.all(err <= 4.5 * r.se), (err, r.se)
    # predicted spread of one seed's estimate in normalised units: sqrt((|g_u|^2 + g_i^2) / N)
    g_u = A.T * SCALE[:, None]
    pred = np.sqrt((np.sum(g_u ** 2, 0)[None] + g_u ** 2) / 400) / SCALE[:, None]
    np.testing.assert_allclose(r.std, pred, rtol=0.8)                      # 6 seeds: a rough spread
    np.testing.assert_allclose(r.se, pred / np.sqrt(6), rtol=0.15)        # 2400 pair terms: steady
    assert np.all(r.dof == 6 * 400 - 1)
    assert r.evaluations == 2 * 400 * 6 + 1 and r.pairs == 400


def test_es_sees_a_jump_that_forward_mode_cannot():
    """A step (a contact switching on) has zero derivative almost everywhere; the Gaussian-
    smoothed step has slope pdf(0) / sigma per normalised unit, which ES estimates."""
    f = lambda th: (th[:, :1] > 0).astype(jnp.float32)                    # noqa: E731
    th0, sc = np.zeros(1, np.float32), np.ones(1, np.float32)
    sigma = 0.05
    r = S.es_sensitivity(jax.jit(f), th0, sc, [0], sigma=sigma, pairs=2000, seeds=4,
                         key=jax.random.PRNGKey(0), batch=4096)
    true = 1.0 / (sigma * np.sqrt(2 * np.pi))                              # 7.98 per unit
    assert abs(r.mean[0, 0] - true) < 4 * r.se[0, 0] and r.se[0, 0] < 0.1 * true
    fw = S.fwd_sensitivity(f, th0, sc, [0], sigma=sigma, seeds=4)
    assert np.all(fw.per_seed == 0)


def test_non_finite_points_are_left_out():
    def f(th):
        y = th[:, :1] * 2.0
        return jnp.concatenate([y, jnp.where(th[:, 1:2] > 0, jnp.nan, y)], -1)
    r = S.es_sensitivity(jax.jit(f), np.array([1.0, 0.0], np.float32), np.ones(2, np.float32), [0, 1],
                         sigma=0.1, pairs=64, seeds=3, batch=512)
    assert np.all(r.n_ok[:, 0] == 3) and np.all(np.isfinite(r.mean[:, 0]))
    assert np.all(r.n_ok[:, 1] == 0) and np.all(np.isnan(r.mean[:, 1]))
    mean, std, se, n = S.seed_statistics(np.array([[[1.0]], [[np.nan]], [[3.0]]]))
    assert mean[0, 0] == 2.0 and n[0, 0] == 2 and np.isclose(std[0, 0], np.sqrt(2.0))
    assert np.isclose(se[0, 0], 1.0)


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        S.fwd_sensitivity(quad, THETA, SCALE, [5])
    with pytest.raises(ValueError):
        S.es_sensitivity(quad, THETA, SCALE, [0], sigma=0.0)
    with pytest.raises(ValueError):
        S.fwd_sensitivity(quad, THETA, np.zeros(3, np.float32), [0])


def test_choose_estimator_rule():
    est, why = S.choose_estimator(ground_contact=True, peak_load_bw=4.2)
    assert est == "es" and "4.2 BW" in why
    est, why = S.choose_estimator(ground_contact=False, limit_contact=True, limit_fraction=0.3)
    assert est == "es" and "30 %" in why
    assert S.choose_estimator(ground_contact=False, limit_contact=False)[0] == "fwd"
    assert S.choose_estimator(body_measures=False, ground_contact=True, limit_contact=True)[0] == "fwd"


def test_significance_is_a_student_t_test():
    mean, se = np.array([[3.0, 3.0, 1.0, np.nan, 0.0, 0.2]]), np.array([[1.0, 1.0, 1.0, 1.0, 0.0, 0.0]])
    sig = S.significant(mean, se, np.array([[63, 3, 63, 63, 63, 3]]))
    assert sig.tolist() == [[True, False, False, False, False, True]]    # t(3) = 3.18 > 3; 0 +- 0 is not


def test_normalisation_ranking_and_groups():
    names = ["rg.sigma_s", "hip1.pf.alpha", "hip1.mn.theta", "reflex.m1.glu_force", "reflex.m1.sol_force",
             "reflex.m3.glu_trunk", "snf.alpha"]
    assert S.param_groups(names) == [("rg", 0, 1), ("hip1", 1, 3), ("reflex.m1", 3, 5),
                                     ("reflex.m3", 5, 6), ("snf", 6, 7)]
    assert [S.group_kind(g, ("hip1",)) for g in ("hip1", "rg", "reflex.m1", "ol", "x")] == \
        ["CPG", "network", "reflex", "open loop", "other"]
    d = np.array([[1.0, 0.0], [-3.0, np.nan], [0.5, 2.0]])
    n = S.normalized(d, np.array([10.0, 1.0, 2.0]))
    np.testing.assert_allclose(n[:, 0], [10.0, -3.0, 1.0])
    top = S.top_k(n, np.ones_like(n), ["a", "b", "c"], k=2)
    assert [t[0] for t in top[0]] == ["a", "b"] and [t[0] for t in top[1]] == ["c", "a"]


# -- smooth measures --------------------------------------------------------------------
@pytest.mark.parametrize("shape", ["sine", "relaxation"])
def test_phase_frequency_and_its_derivative(shape):
    dt, t = 0.01, 0.01 * (1 + np.arange(1000))

    def sig(f):
        x = jnp.sin(2 * jnp.pi * f * t + 0.4)
        return x if shape == "sine" else jnp.tanh(3.0 * x) + 0.3 * jnp.sin(4 * jnp.pi * f * t)

    for f0 in (0.6, 0.93, 1.7):
        est = float(phase_frequency(sig(f0), dt, skip_s=0.5))
        assert abs(est / f0 - 1) < 2e-3, (f0, est)
        d = jax.jvp(lambda f: phase_frequency(sig(f), dt, skip_s=0.5), (jnp.float32(f0),), (jnp.float32(1.0),))[1]
        assert abs(float(d) - 1.0) < (0.01 if shape == "sine" else 0.03), (f0, float(d))


def _traj(T=450, dt=0.01, f=1.0):
    t = dt * (1 + np.arange(T, dtype=np.float32))
    z = np.zeros((1, T), np.float32)
    hip = 0.4 * np.sin(2 * np.pi * f * t)
    q = np.zeros((1, T, 6), np.float32)
    q[0, :, 0], q[0, :, 3] = hip, -hip
    load = lambda ph: (np.sin(2 * np.pi * f * t + ph) > -0.3).astype(np.float32) * 0.7  # noqa: E731
    grf = np.stack([load(0.0), load(np.pi)], -1)[None]                          # each loaded 60 %
    vel = np.stack([np.full(T, 1.2, np.float32), z[0]], -1)[None]
    pos = np.stack([1.2 * t, np.full(T, 0.9, np.float32)], -1)[None]
    return Trajectory(t=t, joint_angle=q, excitation=np.zeros((1, T, 18), np.float32),
                      activation=np.zeros((1, T, 18), np.float32), grf_heel=grf * 0.5, grf_toe=grf * 0.5,
                      pelvis_pos=pos, pelvis_vel=vel, trunk_angle=z, muscle_force=np.zeros((1, T, 18), np.float32),
                      muscle_power=np.zeros((1, T, 18), np.float32), alive=np.ones((1, T), bool))


def test_smooth_measures_of_a_synthetic_walk():
    from mjxgait.analysis.reference import load_default_reference
    from mjxgait.core.types import JOINT_NAMES
    ref = load_default_reference(list(JOINT_NAMES))
    tr = _traj()
    names = ("speed_m_s", "cadence_steps_min", "stride_length_m", "stance_fraction", "foot_load_bw",
             "rms_hip_r_deg", "xcorr")
    m = np.asarray(smooth_measures(tr, {}, ref, dt=0.01, skip_s=0.5, signals=JOINT_NAMES,
                                   periods=np.linspace(0.8, 2.0, 25), n_shifts=20, names=names))[0]
    v = dict(zip(names, m))
    assert abs(v["speed_m_s"] - 1.2) < 1e-5
    assert abs(v["cadence_steps_min"] - 120.0) < 0.5                       # 120 x 1 Hz
    assert abs(v["stride_length_m"] - 1.2) < 0.01
    share = 0.5 + np.arcsin(0.3) / np.pi                                   # sin > -0.3: 0.597
    assert abs(v["stance_fraction"] - share) < 0.01                        # 4 whole cycles in the window
    assert abs(v["foot_load_bw"] - 2 * 0.7 * share) < 0.01
    assert 0 < v["rms_hip_r_deg"] < 40 and 0.5 < v["xcorr"] <= 1.0
    assert set(names) < set(MEASURES)
    with pytest.raises(ValueError, match="rhythm generator"):
        smooth_measures(tr, {}, ref, dt=0.01, skip_s=0.5, signals=JOINT_NAMES, periods=[1.0], n_shifts=4,
                        names=("rhythm_hz",))
