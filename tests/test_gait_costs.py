"""Physiological cost terms (mjxgait.analysis.gait.costs) on synthetic trajectories with known values."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.analysis import objectives as O
from mjxgait.analysis.gait import costs as C
from mjxgait.analysis.reference import load_default_reference
from mjxgait.core.types import JOINT_NAMES, Trajectory
from mjxgait.scenario.config import load_config

DT, T = 0.01, 400
COST_TERMS = ("speed_band", "effort", "grf_excess", "limit", "trunk", "cot")
KW = dict(dt=DT, reference=load_default_reference(), signals=JOINT_NAMES, periods=(1.0, 1.1), body_mass=74.53)


def objective(weights, **settings):
    return dataclasses.replace(load_config().objective, weights=weights, **settings)
RANGE = np.array([[-0.698, 2.094], [-2.094, -0.0873], [-1.047, 1.047]] * 2, np.float32)


def traj(knee=-0.3, ankle=0.0, act=0.2, grf=(0.6, 0.5), trunk=0.0, fall_at=None, power=300.0):
    t = DT * (1 + np.arange(T))
    ja = np.zeros((T, 6))
    ja[:, [1, 4]] = knee
    ja[:, [2, 5]] = ankle
    heel = np.tile(np.asarray(grf, float)[None], (T, 1))
    alive = np.ones(T, bool) if fall_at is None else t < fall_at
    z = np.zeros((T, 2))
    return Trajectory(t=t, joint_angle=ja, excitation=np.full((T, 18), act),
                      activation=np.full((T, 18), act), grf_heel=heel, grf_toe=z,
                      pelvis_pos=np.stack([1.2 * t, 0.9 + 0 * t], -1), pelvis_vel=z,
                      trunk_angle=trunk + 0 * t, muscle_force=np.zeros((T, 18)),
                      muscle_power=np.zeros((T, 18)), alive=alive, metabolic_energy=power * t)


def stack(ts):
    out = jax.tree_util.tree_map(lambda *x: jnp.asarray(np.stack(x)), *ts)
    return out._replace(t=out.t[0])


def test_speed_band():
    v = jnp.asarray([0.8, 1.1, 1.25, 1.4, 1.7])
    np.testing.assert_allclose(C.speed_band(v, 1.1, 1.4), [-0.3, 0, 0, 0, -0.3], atol=1e-6)


def test_effort_is_mean_activation_cubed():
    b = stack([traj(act=0.2), traj(act=0.5), traj(act=1.5)])     # clipped to 1
    m = C.sample_mask(b, 0.0, DT)
    np.testing.assert_allclose(C.effort(b, m), [-0.008, -0.125, -1.0], rtol=1e-5)


def test_grf_excess_only_above_threshold():
    b = stack([traj(grf=(1.0, 1.2)), traj(grf=(2.0, 1.0)), traj(grf=(3.4, 1.8))])
    m = C.sample_mask(b, 0.0, DT)
    np.testing.assert_allclose(C.grf_excess(b, m, 1.5), [0.0, -0.5, -(1.9 + 0.3)], rtol=1e-5)


def test_limit_engagement_ramps_to_one_on_the_limit():
    hi_knee = float(RANGE[1, 1])
    b = stack([traj(knee=-0.5), traj(knee=hi_knee), traj(knee=hi_knee - 0.0175),
               traj(knee=-0.5, ankle=float(RANGE[2, 0]))])
    m = C.sample_mask(b, 0.0, DT)
    e = np.asarray(C.limit_engagement(b, m, RANGE, margin=0.035))
    # four watched joints: two knees on the limit -> mean 0.5; half-way into the margin -> 0.25
    np.testing.assert_allclose(e, [0.0, -0.5, -0.25, -0.5], atol=1e-3)


def test_trunk_and_mask_skip_and_fall():
    b = stack([traj(trunk=0.1), traj(trunk=0.1, fall_at=1.0)])
    m = C.sample_mask(b, 2.0, DT)
    np.testing.assert_allclose(C.trunk_rms(b, m, 0.0), [-0.1, 0.0], atol=1e-6)  # fallen: no samples
    np.testing.assert_allclose(C.trunk_rms(b, C.sample_mask(b, 0.0, DT), 0.1), [0, 0], atol=1e-6)


def test_evaluate_reports_cost_terms_and_weights_them():
    b = stack([traj(grf=(2.0, 1.0)), traj(act=0.5)])
    w = {"effort": 2.0, "grf_excess": 1.0, "limit": 1.0, "speed_band": 1.0, "trunk": 1.0}
    o = objective(w, skip_s=0.5)
    fit, terms = jax.jit(lambda x: O.evaluate(x, o, joint_range=RANGE, **KW))(b)
    for k in COST_TERMS:
        assert k in terms and terms[k].shape == (2,)
    np.testing.assert_allclose(fit, sum(v * terms[k] for k, v in w.items()), rtol=1e-6)
    np.testing.assert_allclose(terms["grf_excess"], [-0.5, 0.0], rtol=1e-5)
    assert float(terms["effort"][1]) < float(terms["effort"][0])
    assert set(COST_TERMS) <= set(O.TERMS) and len(JOINT_NAMES) == RANGE.shape[0]


def test_foot_load_target_without_harness():
    b = stack([traj(grf=(0.5, 0.5)), traj(grf=(0.4, 0.4))])
    _, t = O.evaluate(b, objective({"foot_load": 1.0}, skip_s=0.0, target_foot_load=1.0), **KW)
    np.testing.assert_allclose(t["foot_load"], [0.0, -0.2], atol=1e-5)



def test_cost_of_transport_is_energy_per_mass_and_distance():
    """300 W at 1.2 m/s for a 74.53-kg body: 300 / (74.53 * 1.2) = 3.354 J/kg/m; a body that
    stands still pays per 0.1 m; the term is the negative CoT (higher is better)."""
    b = stack([traj(power=300.0), traj(power=600.0)])
    cot = C.cost_of_transport(b, 2.0, DT, 74.53)
    np.testing.assert_allclose(-np.asarray(cot), [300 / (74.53 * 1.2), 600 / (74.53 * 1.2)], rtol=2e-3)
    still = traj()._replace(pelvis_pos=np.stack([0 * DT * np.arange(400), 0.9 + 0 * np.arange(400)], -1))
    s = stack([still, still])
    e = float(s.metabolic_energy[0, -1] - s.metabolic_energy[0, int(round(2.0 / DT)) - 1])
    np.testing.assert_allclose(-np.asarray(C.cost_of_transport(s, 2.0, DT, 74.53)), e / (74.53 * 0.1), rtol=1e-5)
