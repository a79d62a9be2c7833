"""Reflex walking controller (mjxgait/spinal/reflex_gait.py, reflex_sg2015.py): each reflex against its
afferent with the published sign, gain and loop delay, driven tick by tick with hand-built
sensors (no MJX)."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.body.model import body_facts
from mjxgait.spinal import reflex_gait as rg
from mjxgait.spinal.leg import leg_angle
from mjxgait.scenario.config import ConfigError, load_config
from mjxgait.scenario.experiment import make_controller_from_config
from mjxgait.core.types import MUSCLE_NAMES, Sensors

M = {n: i for i, n in enumerate(MUSCLE_NAMES)}
DT = 0.005
BODY = body_facts("gait2d")
CTRL = {v: rg.GaitReflexController(variant=v, dt=DT, thigh=BODY.thigh, shank=BODY.shank) for v in rg.VARIANTS}


@pytest.fixture(scope="module")
def run():
    """run(variant, sensor list, params dict) -> (u (T, 18), aux of every tick), jitted scan."""
    fns = {}

    def go(variant, sensors, **over):
        c = CTRL[variant]
        if variant not in fns:
            def f(p, seq):
                def body(st, s):
                    st, u, aux = c.step(p, st, s, 0.0)
                    return st, (u, aux)
                return jax.lax.scan(body, c.init(p), seq)[1]
            fns[variant] = jax.jit(f)
        names = {n.split(".", 1)[1]: n for n in c.spec.names}
        p = c.spec.defaults().copy()
        for k, v in over.items():
            p[c.spec.index(names[k.replace("__", ".")])] = v
        seq = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *sensors)
        u, aux = fns[variant](jnp.asarray(p), seq)
        return np.asarray(u), jax.tree_util.tree_map(np.asarray, aux)
    return go


def sens(grf=(1.0, 0.0), force=None, length=None, trunk=0.105, dtrunk=0.0, joints=None,
         jvel=None, vx=1.2):
    f = np.full(18, 0.1, np.float32)
    ln = np.full(18, 0.5, np.float32)          # below every length offset
    for d, a in ((force, f), (length, ln)):
        for k, v in (d or {}).items():
            a[M[k]] = v
    ja = np.array([0.1, -0.3, 0.0, 0.1, -0.3, 0.0], np.float32) if joints is None else np.asarray(joints, np.float32)
    jv = np.zeros(6, np.float32) if jvel is None else np.asarray(jvel, np.float32)
    g = np.asarray(grf, np.float32)
    return Sensors(jnp.asarray(ln), jnp.zeros(18), jnp.asarray(f), jnp.asarray(g * 0.5),
                   jnp.asarray(g * 0.5), jnp.float32(trunk), jnp.float32(dtrunk), jnp.asarray(ja),
                   jnp.asarray(jv), jnp.array([0.0, 0.9]), jnp.array([vx, 0.0]))


def step_response(run, variant, before, after, n0=6, n=14, **over):
    return run(variant, [before] * n0 + [after] * (n - n0), **over)[0]


def test_sol_force_feedback_gain_and_20ms_delay(run):
    u = step_response(run, "gh2010", sens(force={"soleus_r": 0.2}), sens(force={"soleus_r": 0.5}))
    sol, d = u[:, M["soleus_r"]], 4                                   # 20 ms / 5 ms ticks
    base = 0.01 + 1.2 * 0.2
    assert np.allclose(sol[d:6 + d], base, atol=1e-6)                 # not before 20 ms
    assert np.allclose(sol[6 + d:], base + 1.2 * 0.3, atol=1e-6)      # G_SOL * dF after
    # SOL -> TA inhibition in stance: TA (length 0.9 > 0.71) drops by G_SOL,TA * dF
    ta = step_response(run, "gh2010", sens(force={"soleus_r": 0.2}, length={"tib_ant_r": 0.9}),
                       sens(force={"soleus_r": 0.5}, length={"tib_ant_r": 0.9}))[:, M["tib_ant_r"]]
    assert ta[6 + d] - ta[5 + d] == pytest.approx(-0.4 * 0.3, abs=1e-6)
    # in swing neither SOL F+ nor the inhibition acts
    u = step_response(run, "gh2010", sens(grf=(0, 0), force={"soleus_r": 0.2}),
                      sens(grf=(0, 0), force={"soleus_r": 0.5}))
    assert np.allclose(u[:, M["soleus_r"]], 0.01, atol=1e-6)


def test_ta_length_feedback_above_offset_only(run):
    lo, hi = sens(grf=(0, 0), length={"tib_ant_r": 0.65}), sens(grf=(0, 0), length={"tib_ant_r": 0.91})
    ta = step_response(run, "gh2010", lo, hi)[:, M["tib_ant_r"]]
    assert np.allclose(ta[:10], 0.01, atol=1e-6)                      # 0.65 < l_off 0.71; 20 ms
    assert ta[10] == pytest.approx(0.01 + 1.1 * (0.91 - 0.71), abs=1e-5)


def test_knee_overextension_inhibits_vas_while_extending(run):
    j = [0.1, -0.05, 0.0, 0.1, -0.3, 0.0]                             # right knee 3 deg flexed
    still = sens(joints=j, force={"vasti_r": 0.3})
    ext = sens(joints=j, force={"vasti_r": 0.3}, jvel=[0, 1.0, 0, 0, 0, 0])
    vas = step_response(run, "gh2010", still, ext)[:, M["vasti_r"]]
    d = 2                                                             # knee: 10 ms
    assert vas[5 + d] == pytest.approx(0.09 + 1.15 * 0.3, abs=1e-5)
    assert vas[6 + d] - vas[5 + d] == pytest.approx(-2.0 * (-0.05 + 0.1745), abs=1e-5)
    assert vas[5 + d] == vas[6 + d - 1]                               # not before 10 ms
    flexed = sens(joints=[0.1, -0.4, 0, 0.1, -0.3, 0], force={"vasti_r": 0.3}, jvel=[0, 1.0, 0, 0, 0, 0])
    vas2 = step_response(run, "gh2010", still, flexed)[:, M["vasti_r"]]
    assert np.allclose(vas2[d:], 0.09 + 1.15 * 0.3, atol=1e-5)         # no inhibition when flexed


def test_trunk_lean_forward_in_stance(run):
    up, fwd = sens(trunk=0.105), sens(trunk=0.105 + 0.1)
    u = step_response(run, "gh2010", up, fwd)
    e = 1.91 * 0.1
    for m in ("glut_max_r", "hamstrings_r"):
        assert u[7, M[m]] - u[6, M[m]] == pytest.approx(1.2 * 1.0 * e, abs=1e-5)  # 5 ms, k_bw grf
        assert u[6, M[m]] == u[5, M[m]]
    assert np.allclose(u[:, M["iliopsoas_r"]], 0.05, atol=1e-6)       # HFL down (stays at S0)
    back = step_response(run, "gh2010", up, sens(trunk=0.105 - 0.1))
    assert back[7, M["iliopsoas_r"]] - back[6, M["iliopsoas_r"]] == pytest.approx(1.2 * e, abs=1e-5)
    # unloaded (swing) leg: no balance drive
    u = step_response(run, "gh2010", sens(grf=(0, 1), trunk=0.105), sens(grf=(0, 1), trunk=0.205))
    assert u[-1, M["glut_max_r"]] == pytest.approx(0.05 + 0.4 * 0.1, abs=1e-5)   # swing GLU F+ only


def test_swing_hfl_length_and_ham_inhibition(run):
    base = dict(grf=(0, 1.0))
    u = step_response(run, "gh2010", sens(**base), sens(**base, length={"iliopsoas_r": 0.9}))
    hfl = u[:, M["iliopsoas_r"]]
    assert hfl[7] - hfl[6] == pytest.approx(0.35 * (0.9 - 0.6), abs=1e-5)
    u = step_response(run, "gh2010", sens(**base, length={"iliopsoas_r": 0.9}),
                      sens(**base, length={"iliopsoas_r": 0.9, "hamstrings_r": 0.9}))
    assert u[7, M["iliopsoas_r"]] < u[6, M["iliopsoas_r"]]            # G_HAM,HFL inhibition


def test_stance_swing_switch_and_double_support(run):
    seq = [sens(grf=(1, 0))] * 3 + [sens(grf=(0, 1))] * 3 + [sens(grf=(1, 1))] * 3
    u, aux = run("gh2010", seq)
    assert np.allclose(aux["stance"][:3], [1, 0]) and np.allclose(aux["stance"][3:6], [0, 1])
    # double support: right leg behind (hip 0.1 vs left leg flexed 0.4) -> HFL +dS, GLU -dS
    j = [-0.2, -0.1, 0, 0.4, -0.1, 0]
    u = step_response(run, "gh2010", sens(grf=(1, 0), joints=j), sens(grf=(1, 1), joints=j))
    assert u[7, M["iliopsoas_r"]] - u[6, M["iliopsoas_r"]] == pytest.approx(0.25, abs=1e-5)
    assert u[7, M["glut_max_r"]] < u[6, M["glut_max_r"]]
    assert u[7, M["iliopsoas_l"]] == pytest.approx(u[6, M["iliopsoas_l"]], abs=1e-6)  # leading leg


def test_leg_angle_geometry():
    gait2d = (BODY.thigh, BODY.shank)
    assert float(leg_angle(0.0, 0.0, 0.0, *gait2d)) == pytest.approx(math.pi / 2)
    assert float(leg_angle(0.5, 0.0, 0.0, *gait2d)) == pytest.approx(math.pi / 2 - 0.5, abs=1e-6)
    assert float(leg_angle(0.5, 0.0, 0.2, *gait2d)) == pytest.approx(math.pi / 2 - 0.3, abs=1e-6)
    # knee flexion moves the ankle back (alpha up), about half the knee angle for equal segments
    a = float(leg_angle(0.0, -0.4, 0.0, 0.4, 0.4))
    assert a == pytest.approx(math.pi / 2 + 0.2, abs=1e-6)


def test_sg2015_swing_hfl_rises_with_leg_angle_error(run):
    c = {k.split(".", 2)[-1]: v for k, v in zip(CTRL["sg2015"].spec.names, CTRL["sg2015"].spec.defaults())}
    # right foot leaves the ground -> swing; hip extended (leg behind target) -> M6 HFL
    seq = [sens(grf=(1, 1))] * 2 + [sens(grf=(0, 1), joints=[0.3, -0.1, 0, 0.2, -0.1, 0])] * 8
    u, aux = run("sg2015", seq)
    ph = aux["sg_phase"]
    assert ph[2, 0, 1] == 1 and ph[2, 0, 2] == 1 and ph[2, 0, 0] == 0   # sw, flex_k
    assert ph[2, 1, 0] == 1                                             # left still stance
    hfl = u[:, M["iliopsoas_r"]]
    a_err = aux["alpha"][-1, 0] - 0.105 - (c["c0"] - c["cv"] * 1.2 - 0.105)
    assert a_err > 0 and hfl[-1] == pytest.approx(0.01 + c["HFL_6_PG"] * a_err, rel=1e-4)
    more = [sens(grf=(1, 1))] * 2 + [sens(grf=(0, 1), joints=[0.1, -0.1, 0, 0.2, -0.1, 0])] * 8
    assert run("sg2015", more)[0][-1, M["iliopsoas_r"]] > hfl[-1]
    # knee flexed past knee_sw_tgt -> hold_k
    flex = seq[:3] + [sens(grf=(0, 1), joints=[0.3, -0.9, 0, 0.2, -0.1, 0])] * 2
    assert run("sg2015", flex)[1]["sg_phase"][-1, 0, 3] == 1


def test_config_registration():
    cfg = load_config(None, ["controller.arch=reflex_gait", "controller.options.variant=sg2015"])
    c = make_controller_from_config(cfg, BODY)
    assert isinstance(c, rg.GaitReflexController) and c.variant == "sg2015"
    with pytest.raises(ConfigError, match="variant"):
        make_controller_from_config(load_config(None, ["controller.arch=reflex_gait",
                                                       "controller.options.variant=gh2011"]), BODY)


def test_walk_start_pose_touches_ground_and_shipped_params_load():
    import mujoco
    from mjxgait.body import model as mdl
    from mjxgait.body import init_state
    from mjxgait.scenario.config import SWEEPS_DIR
    gm = mdl.load_model("gait2d")
    q = init_state.pose_qpos(gm, "walk")
    assert np.allclose(q[gm.joint_qpos], [init_state.WALK_POSE[n] for n in ("hip_r", "knee_r", "ankle_r",
                                                                      "hip_l", "knee_l", "ankle_l")])
    d = mujoco.MjData(gm.mj_model)
    d.qpos[:] = q
    mujoco.mj_kinematics(gm.mj_model, d)
    low = d.geom_xpos[gm.foot_geoms, 2] - gm.mj_model.geom_size[gm.foot_geoms, 0]
    assert low.min() == pytest.approx(-init_state.CONTACT_PENETRATION, abs=1e-9)
    assert np.array_equal(init_state.pose_qpos(gm, "stand"), gm.standing_qpos())
    assert gm.segment_lengths == pytest.approx((0.396, 0.43))
    theta = rg.reflex_gait_spec("gh2010").load(SWEEPS_DIR / "params" / "human_walk.json")
    assert theta.shape == (30,)
