"""Batched closed-loop rollout: determinism, batch == single, failed candidates, freezing
after a fall, gradients, no recompiles."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.body import model as mdl
from mjxgait.body import sim
from mjxgait.spinal.openloop import OpenLoopController


@pytest.fixture(scope="module")
def setup():
    gm = mdl.load_model("gait2d")
    ctrl = OpenLoopController(dt=0.005)
    cfg = sim.SimConfig(duration_s=0.2, control_dt=0.005, record_dt=0.01)
    p0 = np.asarray(ctrl.spec.defaults())
    rng = np.random.default_rng(0)
    P = np.stack([p0, np.clip(p0 * (1 + 0.2 * rng.standard_normal(p0.shape)), 0, None), p0.copy()])
    P[1, 0] = 1.0                                          # period stays in a sane range
    P[2, 5] = np.nan                                       # a poisoned candidate
    res = sim.rollout_batch(gm, ctrl, cfg, P)
    jax.block_until_ready(res)
    return gm, ctrl, cfg, P, res


def test_shapes_and_time_axis(setup):
    gm, ctrl, cfg, P, res = setup
    T = 20
    assert res.traj.joint_angle.shape == (3, T, 6)
    assert res.traj.excitation.shape == (3, T, 18)
    assert res.qpos.shape == (3, T, gm.mj_model.nq)
    np.testing.assert_allclose(np.asarray(res.traj.t[0]), 0.01 * np.arange(1, T + 1), rtol=1e-5)


def test_nan_candidate_fails_alone(setup):
    _, _, _, _, res = setup
    m = jax.device_get(res.metrics)
    assert m.failed.tolist() == [False, False, True]
    assert not m.fell[2]                                   # failed, not "fell"
    assert np.all(np.isfinite(np.asarray(res.traj.joint_angle[:2])))
    assert np.all(np.isfinite(np.asarray(res.qpos[2])))    # frozen at the initial state, no NaN
    assert not np.any(np.asarray(res.traj.alive[2]))


def test_batched_equals_single_and_deterministic(setup):
    gm, ctrl, cfg, P, res = setup
    single = jax.jit(lambda p: sim.rollout(gm, ctrl, cfg, p))
    for i in range(2):
        r1 = single(jnp.asarray(P[i], jnp.float32))
        np.testing.assert_allclose(np.asarray(r1.qpos), np.asarray(res.qpos[i]), atol=2e-4)
        np.testing.assert_allclose(np.asarray(r1.traj.activation), np.asarray(res.traj.activation[i]), atol=2e-4)
    again = sim.rollout_batch(gm, ctrl, cfg, P)
    np.testing.assert_array_equal(np.asarray(again.qpos), np.asarray(res.qpos))


def test_no_recompile_on_repeat(setup):
    gm, ctrl, cfg, P, _ = setup
    fn = sim.make_rollout_fn(gm, ctrl, cfg, 0)
    n = fn._cache_size()
    sim.rollout_batch(gm, ctrl, cfg, P * 1.01)
    assert fn._cache_size() == n


def test_bad_shapes_rejected(setup):
    gm, ctrl, cfg, P, _ = setup
    with pytest.raises(ValueError, match="shape"):
        sim.rollout_batch(gm, ctrl, cfg, P[:, :-1])
    with pytest.raises(ValueError, match="multiple"):
        sim.SimConfig(duration_s=0.2, control_dt=0.0045).counts(gm.timestep)


def test_muscles_follow_excitation(setup):
    """Activation rises towards a burst of excitation with the 10/40 ms time constants."""
    _, _, _, _, res = setup
    u, a = np.asarray(res.traj.excitation[0]), np.asarray(res.traj.activation[0])
    j = int(np.argmax(u.max(0)))
    assert a[:, j].max() > 0.3 * u[:, j].max()
    assert np.all((a >= -1e-6) & (a <= 1 + 1e-6))


def test_gradient_of_displacement_finite_and_matches_fd():
    """jax.grad of pelvis displacement through 50 physics steps (0.05 s) is finite and agrees
    in sign with central finite differences on the strongest components."""
    gm = mdl.load_model("gait2d")
    ctrl = OpenLoopController(dt=0.005)
    cfg = sim.SimConfig(duration_s=0.05, control_dt=0.005, record_dt=0.01)
    p0 = jnp.asarray(ctrl.spec.defaults()).at[1::4].set(0.2)      # tonic 0.2 for every muscle

    def disp(p):
        r = sim.rollout(gm, ctrl, cfg, p)
        return r.qpos[-1, gm.pelvis_qpos[0]] - r.qpos[0, gm.pelvis_qpos[0]] + r.qpos[-1, gm.pelvis_qpos[1]]

    f = jax.jit(disp)
    g = np.asarray(jax.jit(jax.grad(disp))(p0))
    assert np.all(np.isfinite(g))
    assert np.abs(g).max() > 0
    eps = 0.02
    for i in np.argsort(-np.abs(g))[:3]:
        e = jnp.zeros_like(p0).at[i].set(eps)
        fd = (float(f(p0 + e)) - float(f(p0 - e))) / (2 * eps)
        assert np.sign(fd) == np.sign(g[i]), (i, fd, g[i])


@pytest.mark.slow
def test_fall_is_detected_and_frozen():
    """Without the harness and with zero excitation the body falls; from the fall on the
    candidate's state is frozen (metrics are those of the moment of the fall)."""
    gm = mdl.load_model("gait2d")
    ctrl = OpenLoopController(dt=0.005)
    cfg = sim.SimConfig(duration_s=1.5, harness=mdl.HarnessConfig(enabled=False))
    p = np.asarray(ctrl.spec.defaults())
    p[1:] = 0.0
    p[3::4] = 0.5                                         # onset (irrelevant, amp = 0)
    p[4::4] = 0.2                                         # width within bounds
    r = jax.device_get(sim.rollout_batch(gm, ctrl, cfg, p[None]))
    assert r.metrics.fell[0] and not r.metrics.failed[0]
    tf = float(r.metrics.fall_time_s[0])
    assert 0.05 < tf < 1.5
    k = int(np.argmax(~r.traj.alive[0]))
    assert abs(r.traj.t[0, k] - tf) <= 0.01 + 1e-6
    q = r.qpos[0]
    np.testing.assert_array_equal(q[k:], np.broadcast_to(q[k], q[k:].shape))
    assert r.metrics.distance_m[0] == pytest.approx(q[k, gm.pelvis_qpos[0]] - gm.standing_qpos()[gm.pelvis_qpos[0]], abs=1e-5)
