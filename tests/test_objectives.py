"""§4.3.2 objectives and the weighted composite on synthetic Trajectories."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.analysis import objectives as O
from mjxgait.analysis.reference import load_default_reference, periodic_interp
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES, Trajectory
from mjxgait.scenario.config import load_config

DT, T = 0.01, 600
REF = load_default_reference()
SIGNALS = (*JOINT_NAMES, *(f"emg.{m}" for m in MUSCLE_NAMES))
KW = dict(dt=DT, reference=REF, signals=SIGNALS, periods=np.linspace(0.8, 2.0, 25).round(4), body_mass=74.53)


def objective(weights, **settings):
    """The config's objective section with these weights and settings (n_shifts 50 here)."""
    return dataclasses.replace(load_config().objective, weights=weights, **{"n_shifts": 50, **settings})


def traj(period=1.05, t0=0.2, speed=1.2, fall_at=None, power=(10.0, -5.0), noise=0.0, seed=0):
    t = DT * (1 + np.arange(T))
    ref = load_default_reference()
    ja = periodic_interp(ref.select(list(JOINT_NAMES)).mean, (t - t0) / period).T      # (T, 6)
    act = periodic_interp(ref.mean[6:24], (t - t0) / period).T                        # (T, 18)
    ja = ja + noise * np.random.default_rng(seed).normal(size=ja.shape)
    p = np.zeros((T, 18))
    p[:, 0], p[:, 1] = power
    alive = np.ones(T, bool) if fall_at is None else t < fall_at
    z = np.zeros((T, 2))
    return Trajectory(t=t, joint_angle=ja, excitation=act, activation=act, grf_heel=z, grf_toe=z,
                      pelvis_pos=np.stack([speed * t, 0.9 + 0 * t], -1), pelvis_vel=z,
                      trunk_angle=0 * t, muscle_force=p * 0, muscle_power=p, alive=alive)


def stack(ts):
    out = jax.tree_util.tree_map(lambda *x: jnp.asarray(np.stack(x)), *ts)
    return out._replace(t=out.t[0])


@pytest.fixture(scope="module")
def batch():
    return stack([traj(), traj(fall_at=3.0), traj(noise=0.0, period=1.05, t0=0.2, seed=1)._replace(
        joint_angle=np.random.default_rng(2).normal(size=(T, 6)),
        activation=np.random.default_rng(3).uniform(size=(T, 18)))])


def test_distance_speed_work_optimval(batch):
    d = np.asarray(O.distance_walked(batch))
    np.testing.assert_allclose(d, [1.2 * (T - 1) * DT, 1.2 * (3.0 - 2 * DT), 1.2 * (T - 1) * DT], atol=1e-4)
    np.testing.assert_allclose(O.mean_speed(batch), d / (T * DT), rtol=1e-5)
    w = np.asarray(O.positive_work(batch))
    np.testing.assert_allclose(w, [10.0 * T * DT, 10.0 * 299 * DT, 10.0 * T * DT], rtol=1e-5)  # negative power ignored
    np.testing.assert_allclose(O.optimval(batch), -100 * d + w, rtol=1e-5)


def test_composite_and_terms(batch):
    weights = {"xcorr": 1.0, "distance": 0.1, "work": -1e-3, "speed_target": 0.5}
    o = objective(weights, skip_s=1.0)
    fit, terms = jax.jit(lambda b: O.evaluate(b, o, **KW))(batch)
    exp = sum(w * terms[k] for k, w in weights.items())
    np.testing.assert_allclose(fit, exp, rtol=1e-5)
    x = np.asarray(terms["xcorr"])
    assert x[0] > 0.97 and x[2] < 0.65 and x[1] < x[0]          # human-like > fallen > random
    assert abs(float(terms["period_target"][0]) + abs(1.05 - 1.0464)) < 0.06
    np.testing.assert_allclose(terms["fell"], [0, 1, 0])
    np.testing.assert_allclose(terms["optimval"], -np.asarray(O.optimval(batch)), rtol=1e-5)


def test_nan_candidate_gets_fail_fitness(batch):
    bad = batch._replace(joint_angle=batch.joint_angle.at[0, 300:].set(jnp.nan),
                         pelvis_pos=batch.pelvis_pos.at[0, 300:].set(jnp.nan))
    fit, _ = O.evaluate(bad, objective({"xcorr": 1.0, "distance": 1.0}, skip_s=1.0), fail_fitness=-7.0, **KW)
    assert float(fit[0]) == -7.0 and np.all(np.isfinite(np.asarray(fit)))
    assert float(fit[2]) != -7.0


def test_bad_inputs(batch):
    with pytest.raises(ValueError, match="unknown objective terms"):
        O.evaluate(batch, objective({"beauty": 1.0}), **KW)
    with pytest.raises(ValueError, match="unknown signal"):
        O.trajectory_signals(batch, ["elbow_r"])


def test_joint_rmse_sees_amplitude_that_xcorr_ignores():
    """A 3x-amplitude copy of the reference scores ~1 in the normalised §4.4 criterion but
    has a large joint_rmse; the exact copy has ~0."""
    exact = traj()
    big = exact._replace(joint_angle=3.0 * exact.joint_angle)
    b = stack([exact, big])
    _, terms = O.evaluate(b, objective({"xcorr": 1.0, "joint_rmse": 1.0}, skip_s=1.0),
                          **dict(KW, signals=tuple(JOINT_NAMES)))
    x, r = np.asarray(terms["xcorr"]), -np.asarray(terms["joint_rmse"])
    assert x[0] > 0.97 and x[1] > 0.97                  # shape only: both look human
    assert r[0] < 0.03                                    # [rad], grid error of period/phase only
    assert r[1] > 0.2 and r[1] > 10 * r[0]


def test_grf_rmse_and_foot_load_see_unloaded_feet():
    """Feet carrying the reference vertical GRF: grf_rmse ~0 and foot_load near target;
    feet unloaded (body hanging in the harness) or loaded only by 5x spikes: both worse,
    while the shape-only xcorr of the spiky GRF stays high."""
    ref = load_default_reference()
    g = ref.select(list(O.GRF_NAMES)).mean                               # (2, n) [BW]
    exact = traj()
    t = exact.t
    grf = periodic_interp(g, (t - 0.2) / 1.05).T                          # (T, 2)
    half = np.zeros_like(grf)
    loaded = exact._replace(grf_heel=0.5 * grf, grf_toe=0.5 * grf)
    unloaded = exact._replace(grf_heel=half, grf_toe=half)
    spiky = exact._replace(grf_heel=5.0 * grf ** 4 / np.max(grf) ** 3, grf_toe=half)
    b = stack([loaded, unloaded, spiky])
    o = objective({"xcorr": 1.0, "grf_rmse": 1.0, "foot_load": 1.0}, skip_s=1.0)
    _, terms = O.evaluate(b, o, **dict(KW, signals=(*JOINT_NAMES, *O.GRF_NAMES)))
    r, fl = -np.asarray(terms["grf_rmse"]), np.asarray(O.foot_load(b, 1.0, DT))
    np.testing.assert_allclose(fl[0], np.mean(np.sum(grf[t >= 1.0], -1)), rtol=1e-4)
    assert r[0] < 0.05 and r[1] > 0.3 and r[2] > 0.3                     # [BW]
    assert fl[1] == 0.0 and abs(float(terms["foot_load"][1]) + o.target_foot_load) < 1e-6
    assert float(terms["foot_load"][0]) > float(terms["foot_load"][1])
    with pytest.raises(ValueError, match="grf_rmse"):
        O.evaluate(b, objective({"grf_rmse": 1.0}, skip_s=1.0), **dict(KW, signals=tuple(JOINT_NAMES)))


def _late_alive(x):
    """A term by location (``"test_objectives:_late_alive"``): [s] alive after skip_s."""
    return jnp.sum(x.mask, -1) * x.dt


def test_a_term_is_one_function_and_one_entry(batch, monkeypatch):
    """Registering a term: a function of the Inputs plus an entry in TERMS; its weight comes
    from the objective section, its settings too (here o.skip_s through x.mask)."""
    def late_alive(x: O.Inputs):
        return jnp.sum(x.mask, -1) * x.dt                      # [s] alive after skip_s
    monkeypatch.setitem(O.TERMS, "late_alive", O.Term(late_alive))
    o = objective({"late_alive": 2.0, "distance": 1.0}, skip_s=1.0)
    fit, terms = O.evaluate(batch, o, **KW)
    np.testing.assert_allclose(terms["late_alive"], [T * DT - 1.0 + DT, 3.0 - 1.0, T * DT - 1.0 + DT], atol=2 * DT)
    np.testing.assert_allclose(fit, 2.0 * terms["late_alive"] + terms["distance"], rtol=1e-6)
    # a term that is not always computed appears only when weighted
    monkeypatch.setitem(O.TERMS, "late_alive", O.Term(late_alive, always=False))
    assert "late_alive" not in O.evaluate(batch, objective({"distance": 1.0}), **KW)[1]
    # the settings come from the section: another skip_s gives another value
    _, t2 = O.evaluate(batch, objective({"late_alive": 1.0}, skip_s=2.0), **KW)
    np.testing.assert_allclose(terms["late_alive"] - t2["late_alive"], [1.0, 1.0, 1.0], atol=2 * DT)
    # the same function registered by its location (no import in objectives.py)
    monkeypatch.setitem(O.TERMS, "late_alive", O.Term(f"{__name__}:_late_alive"))
    np.testing.assert_allclose(O.evaluate(batch, o, **KW)[1]["late_alive"], terms["late_alive"])
