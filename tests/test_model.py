"""gait2d model and mjxgait.body.model readers: compiles in C and MJX, MJX == C, joint signs,
fibre lengths, harness, ground reaction, gradients, sensors.

One module-scoped jitted, vmapped 2 s rollout (3 cases) serves several tests.
"""
from __future__ import annotations

import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjxgait.body.harness import apply_harness, harness_force, harness_wrench
from mjxgait.body.model import load_model, sensors
from mjxgait.core.schema import HarnessConfig
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES

N_CMP = 1000      # MJX vs C: 1 s at 1 ms
N_ROLL = 2000     # harness / fall: 2 s
U_CMP = 0.2       # constant excitation of every muscle in the comparison


def _c_data(gm, qpos=None):
    d = mujoco.MjData(gm.mj_model)
    d.qpos[:] = gm.standing_qpos() if qpos is None else qpos
    mujoco.mj_forward(gm.mj_model, d)
    return d


@pytest.fixture(scope="module")
def rollouts(gait2d):
    """Cases: 0 = excitation 0.2 + harness, 1 = zero excitation + harness,
    2 = zero excitation, no harness. Returns per-step qpos, tendon length, actuator force,
    sensordata (B, N_ROLL, .) and the compile(+first run) time."""
    gm = gait2d
    cfg = HarnessConfig()
    d0 = gm.make_data()

    def one(u, on):
        d = d0.replace(ctrl=jnp.full(gm.mj_model.nu, u, d0.ctrl.dtype))

        def step(d, _):
            dh = apply_harness(gm, cfg, d)
            d = mjx.step(gm.mjx_model, d.replace(xfrc_applied=dh.xfrc_applied * on))
            return d, (d.qpos, d.ten_length, d.actuator_force, d.sensordata)

        return jax.lax.scan(step, d, None, length=N_ROLL)[1]

    f = jax.jit(jax.vmap(one))
    args = (jnp.array([U_CMP, 0.0, 0.0]), jnp.array([1.0, 1.0, 0.0]))
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*args))
    compile_s = time.perf_counter() - t0
    names = ("qpos", "ten_length", "actuator_force", "sensordata")
    return dict({k: np.asarray(v) for k, v in zip(names, out)}, compile_s=compile_s)


@pytest.fixture(scope="module")
def c_reference(gait2d):
    """MuJoCo C run of case 0 (same harness wrench, computed by the same function)."""
    gm = gait2d
    cfg = HarnessConfig()
    wrench = jax.jit(lambda q, v, com: harness_wrench(
        gm, cfg, SimpleNamespace(qpos=q, qvel=v, subtree_com=com, geom_xpos=None)))
    d = _c_data(gm)
    d.ctrl[:] = U_CMP
    rec = {k: [] for k in ("qpos", "ten_length", "actuator_force", "sensordata")}
    for _ in range(N_CMP):
        d.xfrc_applied[gm.pelvis_body] = np.asarray(wrench(d.qpos, d.qvel, d.subtree_com))
        mujoco.mj_step(gm.mj_model, d)
        for k in rec:
            rec[k].append(getattr(d, k).copy())
    return {k: np.array(v) for k, v in rec.items()}


def test_compiles_c_and_mjx(gait2d):
    m = gait2d.mj_model
    assert (m.nq, m.nv, m.nu, m.ntendon) == (9, 9, 18, 18)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER and m.opt.iterations == 1
    assert abs(float(np.sum(m.body_mass)) - 74.5314) < 1e-3          # H0918 masses
    assert abs(gait2d.body_weight - 74.5314 * 9.81) < 0.01
    assert isinstance(gait2d.mjx_model, mjx.Model)
    assert [m.actuator(int(i)).name for i in gait2d.muscle_actuator_ids] == list(MUSCLE_NAMES)
    assert [m.joint(m.dof_jntid[i]).name for i in gait2d.joint_qvel] == list(JOINT_NAMES)
    np.testing.assert_allclose(m.actuator_dynprm[:, :3], [[0.01, 0.04, 0.01]] * 18)   # Eq. 3.1, tausmooth
    assert hash(gait2d) == hash(gait2d) and gait2d != load_model("gait2d")   # identity hash
    # H0918 numbers round-trip through the XML
    i = MUSCLE_NAMES.index("soleus_r")
    assert (gait2d.lopt[i], gait2d.lslack[i], gait2d.fmax[i]) == pytest.approx((0.05, 0.25, 3549.0), rel=1e-5)
    assert m.actuator_gainprm[gait2d.muscle_actuator_ids[i], 2] == pytest.approx(3549 * np.cos(0.436332), rel=1e-4)


def test_options_override_and_missing_file():
    gm = load_model("gait2d", timestep=0.0005, iterations=2, ls_iterations=6, integrator="RK4")
    assert gm.timestep == 0.0005 and gm.mj_model.opt.iterations == 2
    assert gm.mj_model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    with pytest.raises(FileNotFoundError, match="no_such_model"):
        load_model("no_such_model")


def test_mjx_matches_c(rollouts, c_reference):
    """Same model, same constant excitation (0.2) and harness, 1 s. Measured (float32 MJX
    vs float64 C): qpos 2.4e-4, tendon length 1.3e-5 m, actuator force 2.6 N (0.4 % of peak),
    touch 10 N.
    Without the harness the body falls backwards and the fall's chaos amplifies float32
    round-off: agreement 2e-5 over 0.5 s, 0.3 rad at 1 s (see models/README.md)."""
    err = {k: float(np.max(np.abs(rollouts[k][0, :N_CMP] - c_reference[k]))) for k in c_reference}
    print("MJX vs C max abs diff over 1 s:", err, "compile+run [s]:", round(rollouts["compile_s"], 1))
    assert err["qpos"] < 2e-3
    assert err["ten_length"] < 1e-4
    assert err["actuator_force"] < 0.02 * np.max(np.abs(c_reference["actuator_force"]))
    assert err["sensordata"] < 0.03 * 731.0          # touch sensors [N] agree too (measured 10 N)
    assert np.max(np.abs(c_reference["actuator_force"])) > 100.0   # muscles really pull


def test_harness_holds_and_no_harness_falls(rollouts, gait2d):
    z = rollouts["qpos"][:, :, gait2d.pelvis_qpos[1]]
    assert np.all(np.isfinite(rollouts["qpos"][1]))
    assert z[1].min() > 0.6, f"with harness, zero excitation: pelvis dropped to {z[1].min():.3f} m"
    assert z[2, -1] < 0.6, f"without harness the relaxed model should fall, pelvis z {z[2, -1]:.3f}"


def test_harness_force_at_standing(gait2d):
    d = _c_data(gait2d)
    f = np.asarray(harness_force(gait2d, HarnessConfig(), d))
    frac = f[2] / gait2d.body_weight
    assert 0.1 < frac < 0.35, frac                       # ~25 % body weight (README)
    assert np.all(np.asarray(harness_force(gait2d, HarnessConfig(anchor_height=1.0), d)) == 0)  # slack
    d.qvel[gait2d.pelvis_qvel[1]] = -0.5                 # falling: damping adds tension
    assert harness_force(gait2d, HarnessConfig(), d)[2] > f[2] + 100
    off = apply_harness(gait2d, HarnessConfig(enabled=False), gait2d.make_data())
    assert float(jnp.abs(off.xfrc_applied).max()) == 0.0


def test_joint_sign_conventions(gait2d):
    m, gm = gait2d.mj_model, gait2d
    q0 = gm.standing_qpos()
    base = _c_data(gm, q0)
    adr = dict(zip(JOINT_NAMES, gm.joint_qpos))
    L = lambda d, n: d.actuator_length[gm.muscle_actuator_ids[MUSCLE_NAMES.index(n)]]  # noqa: E731
    xb = lambda d, b: d.xpos[m.body(b).id]                                              # noqa: E731

    q = q0.copy(); q[adr["hip_r"]] += 0.4                              # hip flexion > 0
    d = _c_data(gm, q)
    assert xb(d, "tibia_r")[0] - xb(d, "femur_r")[0] > xb(base, "tibia_r")[0] - xb(base, "femur_r")[0] + 0.1
    assert L(d, "glut_max_r") > L(base, "glut_max_r") and L(d, "iliopsoas_r") < L(base, "iliopsoas_r")

    q = q0.copy(); q[adr["knee_r"]] -= 0.6                             # knee flexion < 0
    d = _c_data(gm, q)
    assert xb(d, "calcn_r")[0] < xb(d, "tibia_r")[0] - 0.1             # shank swings backwards
    assert L(d, "vasti_r") > L(base, "vasti_r") and L(d, "bifemsh_r") < L(base, "bifemsh_r")

    q = q0.copy(); q[adr["ankle_r"]] += 0.3                            # dorsiflexion > 0
    d = _c_data(gm, q)
    toe, heel = d.geom_xpos[m.geom("toe_r").id], d.geom_xpos[m.geom("heel_r").id]
    assert toe[2] - heel[2] > 0.03
    assert L(d, "soleus_r") > L(base, "soleus_r") and L(d, "tib_ant_r") < L(base, "tib_ant_r")

    q = q0.copy(); q[gm.pelvis_qpos[2]] += 0.3                         # tilt > 0 = leaning back
    d = _c_data(gm, q)
    assert xb(d, "torso")[0] < xb(base, "torso")[0]
    # right leg is at y < 0 (MuJoCo y = left), left leg at y > 0
    assert xb(base, "femur_r")[1] < 0 < xb(base, "femur_l")[1]


def test_fibre_length_at_standing(gait2d):
    """(l - lslack)/lopt at the stand keyframe. glut_max and vasti sit at 0.56-0.57 lopt in
    upright stance in H0918 with a rigid tendon (hip 0, knee -5.7 deg); they are in range
    once hip and knee flex as at initial contact (0.45, -0.35 rad)."""
    gm = gait2d
    d = _c_data(gm)
    ln = (d.actuator_length[gm.muscle_actuator_ids] - gm.lslack) / gm.lopt
    short = [MUSCLE_NAMES.index(f"{b}_{s}") for b in ("glut_max", "vasti") for s in "rl"]
    others = np.setdiff1d(np.arange(18), short)
    assert np.all((ln[others] > 0.7) & (ln[others] < 1.2)), dict(zip(MUSCLE_NAMES, ln.round(3)))
    assert np.all((ln[short] > 0.5) & (ln[short] < 0.7))
    q = gm.standing_qpos()
    for s in "rl":
        q[gm.joint_qpos[JOINT_NAMES.index(f"hip_{s}")]] = 0.45
        q[gm.joint_qpos[JOINT_NAMES.index(f"knee_{s}")]] = -0.35
    d = _c_data(gm, q)
    ln2 = (d.actuator_length[gm.muscle_actuator_ids] - gm.lslack) / gm.lopt
    assert np.all(ln2[short] > 0.7), ln2[short]


def test_grf_equals_body_weight_when_held(gait2d):
    """Posture held by test-only joint springs (3 kN m/rad about the stand pose), zero
    excitation, no harness: after 1 s the touch sensors carry the body weight."""
    m = mujoco.MjModel.from_xml_path(str(gait2d.path))
    q0 = gait2d.standing_qpos()
    for j in JOINT_NAMES:
        jid = m.joint(j).id
        m.jnt_stiffness[jid] = 3000.0
        m.qpos_spring[m.jnt_qposadr[jid]] = q0[m.jnt_qposadr[jid]]
        m.dof_damping[m.jnt_dofadr[jid]] = 30.0
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    tot = []
    for i in range(1000):
        mujoco.mj_step(m, d)
        if i >= 800:
            tot.append(d.sensordata.copy())
    tot = np.mean(tot, 0)
    assert np.sum(tot) / gait2d.body_weight == pytest.approx(1.0, abs=0.05)
    assert np.all(tot > 0)            # both heels and toes loaded
    assert tot[0] == pytest.approx(tot[2], rel=0.05)  # heel r ~ heel l (symmetric stance)


@pytest.mark.full_check
def test_gradient_through_steps_is_finite(gait2d):
    """Reverse-mode gradient of the pelvis height after 30 steps w.r.t. a constant
    excitation (activation dynamics with tausmooth = 0.01, iterations = 1). CI checks a
    gradient through MJX against finite differences in test_sim.py."""
    gm = gait2d
    d0 = gm.make_data()

    def loss(u):
        d = d0.replace(ctrl=u)
        d = jax.lax.fori_loop(0, 30, lambda _, d: mjx.step(gm.mjx_model, d), d)
        return d.qpos[gm.pelvis_qpos[1]] + 0.1 * jnp.sum(d.act)

    u = jnp.full(18, 0.3, jnp.float32)
    g = np.asarray(jax.jit(jax.grad(loss))(u))
    assert np.all(np.isfinite(g)), g
    assert np.max(np.abs(g)) > 1e-4
    # matches a central finite difference along a random direction (measured: 0.1 %)
    v = np.random.default_rng(0).normal(size=18).astype(np.float32)
    v /= np.linalg.norm(v)
    f = jax.jit(loss)
    fd = (float(f(u + 1e-2 * v)) - float(f(u - 1e-2 * v))) / 2e-2
    assert float(g @ v) == pytest.approx(fd, rel=0.05, abs=1e-3)


def test_sensors_values_and_units(gait2d):
    gm = gait2d
    d = gm.make_data()
    s = jax.tree_util.tree_map(np.asarray, sensors(gm, d))
    for name, v in s._asdict().items():
        assert np.all(np.isfinite(v)), name
    assert s.muscle_length.shape == (18,) and s.grf_heel.shape == (2,) and s.joint_angle.shape == (6,)
    c = _c_data(gm)
    np.testing.assert_allclose(s.muscle_length, (c.actuator_length[gm.muscle_actuator_ids] - gm.lslack) / gm.lopt,
                               atol=1e-5)
    assert np.all(s.muscle_force >= 0) and np.all(s.muscle_force < 1.5)
    np.testing.assert_allclose(s.pelvis_pos, gm.standing_qpos()[gm.pelvis_qpos[:2]], atol=1e-6)
    np.testing.assert_allclose(s.joint_angle, gm.standing_qpos()[gm.joint_qpos], atol=1e-6)
    assert s.trunk_angle == pytest.approx(0.0, abs=1e-6)
    assert 0.5 < float(np.sum(s.grf_heel) + np.sum(s.grf_toe)) < 1.5   # [body weight]
    # velocities [lopt/s]: hip flexion lengthens glut_max, shortens iliopsoas; tilt back = lean rate < 0
    qvel = np.zeros(gm.mj_model.nv)
    qvel[gm.joint_qvel[0]] = 1.0
    qvel[gm.pelvis_qvel[2]] = 0.5
    s2 = sensors(gm, gm.make_data(qvel=qvel))
    i = MUSCLE_NAMES.index
    assert s2.muscle_velocity[i("glut_max_r")] > 0.1 and s2.muscle_velocity[i("iliopsoas_r")] < -0.1
    assert abs(float(s2.muscle_velocity[i("glut_max_l")])) < 1e-4   # left hip still: no change
    assert float(s2.trunk_angvel) == pytest.approx(-0.5)
    assert float(s2.joint_vel[0]) == pytest.approx(1.0)


def test_harness_window_switches_the_force_by_time(gait2d):
    """harness.window_s = (t0, t1): the wrench is the harness's inside [t0, t1), zero outside."""
    import jax.numpy as jnp
    d = gait2d.make_data()
    d = d.replace(qpos=d.qpos.at[gait2d.pelvis_qpos[1]].add(-0.1))      # lower: the elastic pulls
    always = apply_harness(gait2d, HarnessConfig(), d).xfrc_applied[gait2d.pelvis_body]
    assert float(always[2]) > 0.0
    for t, on in ((0.5, False), (1.0, True), (1.99, True), (2.0, False)):
        w = apply_harness(gait2d, HarnessConfig(window_s=(1.0, 2.0)),
                          d.replace(time=jnp.float32(t))).xfrc_applied[gait2d.pelvis_body]
        np.testing.assert_array_equal(np.asarray(w), np.asarray(always) if on else 0.0)
    with pytest.raises(ValueError, match="window_s"):
        HarnessConfig(window_s=(2.0, 1.0))
