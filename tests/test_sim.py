"""Batched closed-loop rollout: determinism, batch == single, failed candidates, freezing
after a fall, gradients, no recompiles."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxgait.body import model as mdl
from mjxgait.body import sim
from mjxgait.core.schema import HarnessConfig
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
    q = np.asarray(res.qpos)                               # the record rows read that state
    np.testing.assert_array_equal(np.asarray(res.traj.joint_angle), q[..., gm.joint_qpos])
    np.testing.assert_array_equal(np.asarray(res.traj.pelvis_pos), q[..., gm.pelvis_qpos[:2]])
    np.testing.assert_array_equal(np.asarray(res.traj.trunk_angle), -q[..., gm.pelvis_qpos[2]])
    assert np.abs(q[:2, -1] - q[:2, 0]).max() > 1e-3       # and the state moves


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


@pytest.fixture(scope="module")
def free_fall():
    """0.1 s of a body raised 1 m (no contact), harness off, every muscle at a constant
    excitation of 0.2 (open loop: tonic 0.2, amplitude 0), initial forward speed 1 m/s."""
    gm = mdl.load_model("gait2d")
    ctrl = OpenLoopController(dt=0.005)
    cfg = sim.SimConfig(duration_s=0.1, control_dt=0.005, record_dt=0.01,
                        harness=HarnessConfig(enabled=False))
    names = ctrl.spec.names
    p = np.asarray(ctrl.spec.defaults(), np.float32)
    p[[i for i, n in enumerate(names) if n.endswith(".tonic")]] = 0.2
    p[[i for i, n in enumerate(names) if n.endswith(".amp")]] = 0.0
    q0 = gm.standing_qpos()
    q0[gm.pelvis_qpos[1]] += 1.0
    v0 = np.zeros(gm.mj_model.nv)
    v0[gm.pelvis_qvel[0]] = 1.0
    d0 = gm.make_data(qpos=q0, qvel=v0)
    r = jax.device_get(jax.jit(lambda p: sim.rollout(gm, ctrl, cfg, p, d0))(jnp.asarray(p)))
    return gm, q0, r


def _com(gm, qpos):
    """Whole-body centre of mass [m] (3,) at ``qpos`` (MuJoCo C kinematics)."""
    d = mujoco.MjData(gm.mj_model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(gm.mj_model, d)
    mujoco.mj_comPos(gm.mj_model, d)
    return d.subtree_com[0].copy()


def test_free_fall_follows_gravity_and_keeps_momentum(free_fall):
    """No contact, no harness: muscles are internal forces, so the whole-body COM falls as
    semi-implicit Euler integrates g (z_n = z_0 - g h^2 n (n + 1) / 2, i.e. 0.5 g t^2 +
    O(h)) and keeps its 1 m/s forward speed, whatever the muscles do."""
    gm, q0, r = free_fall
    assert not r.metrics.failed and np.all(np.isfinite(r.qpos))
    h, g = gm.timestep, float(-gm.mj_model.opt.gravity[2])
    c0 = _com(gm, q0)
    n = np.round(np.asarray(r.traj.t) / h).astype(int)              # physics steps done
    com = np.stack([_com(gm, q) for q in r.qpos])
    np.testing.assert_allclose(com[:, 2] - c0[2], -g * h * h * n * (n + 1) / 2, atol=5e-5)
    np.testing.assert_allclose(com[-1, 2] - c0[2], -0.5 * g * 0.1 ** 2, atol=1e-3)  # 0.049 m
    np.testing.assert_allclose(com[:, 0] - c0[0], 1.0 * n * h, atol=5e-5)
    assert np.abs(r.qpos[-1, gm.joint_qpos] - q0[gm.joint_qpos]).max() > 1e-3    # muscles act


def test_activation_follows_mujoco_muscle_dynamics(free_fall):
    """Constant excitation 0.2 from a = 0: each record sample's activation equals MuJoCo's
    first-order muscle dynamics (mju_muscleDynamics, 10 ms activation time constant scaled
    by 0.5 + 1.5 a) integrated with the model's Euler step."""
    gm, _, r = free_fall
    u, a = np.asarray(r.traj.excitation), np.asarray(r.traj.activation)
    np.testing.assert_allclose(u, 0.2, atol=1e-7)
    m, h = gm.mj_model, gm.timestep
    n = np.round(np.asarray(r.traj.t) / h).astype(int)
    expect = np.zeros_like(a)
    for j, act_id in enumerate(gm.muscle_actuator_ids):
        prm, x = m.actuator_dynprm[act_id, :3], 0.0
        for k in range(1, n[-1] + 1):
            x = x + h * mujoco.mju_muscleDynamics(0.2, x, prm)
            if k in n:
                expect[list(n).index(k), j] = x
    assert 0.1 < expect[-1].min() < 0.2                  # a real rise, not yet at the target
    np.testing.assert_allclose(a, expect, atol=1e-5)


def test_gradient_of_displacement_finite_and_matches_fd():
    """jax.grad of pelvis displacement through 50 physics steps (0.05 s) is finite and equals
    central finite differences (eps = 0.005) on the strongest components within 2 %
    (measured: 0.2 %; eps = 0.02 differs by up to 11 % from curvature)."""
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
    assert np.abs(g).max() > 1e-3
    eps = 0.005
    for i in np.argsort(-np.abs(g))[:3]:
        e = jnp.zeros_like(p0).at[i].set(eps)
        fd = (float(f(p0 + e)) - float(f(p0 - e))) / (2 * eps)
        assert abs(g[i] - fd) <= 0.02 * abs(fd), (i, fd, g[i])


@pytest.mark.slow
def test_fall_is_detected_and_frozen():
    """Without the harness and with zero excitation the body falls; from the fall on the
    candidate's state is frozen (metrics are those of the moment of the fall)."""
    gm = mdl.load_model("gait2d")
    ctrl = OpenLoopController(dt=0.005)
    cfg = sim.SimConfig(duration_s=1.5, harness=HarnessConfig(enabled=False))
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
