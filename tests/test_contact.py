"""gait2d_walk contact (models/README.md, "gait2d_walk"): quiet standing settles on heel and
forefoot, a 5-cm drop lands without rebound, the vertical GRF carries the body weight, and
MJX's touch sensors agree with MuJoCo C.

The posture is held by making every leg hinge a stiff spring-damper about the keyframe
(``jnt_stiffness`` 20 kN m/rad, ``dof_damping`` 200 N m s/rad on a copy of the C model;
Euler integrates the damping implicitly, so it is stable where an explicit PD through
``qfrc_applied`` with this damping is not) and the muscles are switched off (gain and bias
0), so the body is a near-rigid multibody on its four flat-foot sole springs: what is tested is the
contact, not a controller. MuJoCo C (``mj_step``), float64, dt = 1 ms.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjxgait.body.model import load_model

KP, KD = 2.0e4, 200.0          # joint hold [N m/rad], [N m s/rad]
T_SETTLE = 0.1                 # [s] the brief: settled within 0.1 s


@pytest.fixture(scope="module")
def walk():
    return load_model("gait2d_walk")


def _held(gm):
    """Copy of the C model with the leg joints held at the keyframe and muscles off."""
    m = mujoco.MjModel.from_xml_path(str(gm.path))
    q = gm.stand_qpos
    for a in list(gm.joint_qpos):
        j = int(np.nonzero(m.jnt_qposadr == a)[0][0])
        m.jnt_stiffness[j] = KP
        m.qpos_spring[a] = q[a]
        m.dof_damping[m.jnt_dofadr[j]] = KD
    m.actuator_gainprm[:] = 0.0
    m.actuator_biasprm[:] = 0.0
    return m


def _run(gm, seconds, dz=0.0):
    """(t, pelvis z, touch (T, 4) [heel_r, toe_r, heel_l, toe_l] N) from the keyframe + dz."""
    m = _held(gm)
    d = mujoco.MjData(m)
    d.qpos[:] = gm.stand_qpos
    d.qpos[gm.pelvis_qpos[1]] += dz
    n = int(round(seconds / m.opt.timestep))
    z, touch = np.empty(n), np.empty((n, 4))
    adr = [gm.heel_touch_adr[0], gm.toe_touch_adr[0], gm.heel_touch_adr[1], gm.toe_touch_adr[1]]
    for i in range(n):
        mujoco.mj_step(m, d)
        z[i] = d.qpos[gm.pelvis_qpos[1]]
        touch[i] = d.sensordata[adr]       # sensors of the state before this step (lag 1 step)
    return np.arange(1, n + 1) * m.opt.timestep, z, touch


@pytest.fixture(scope="module")
def standing(walk):
    return _run(walk, 0.5)


@pytest.fixture(scope="module")
def drop(walk):
    return _run(walk, 0.6, dz=0.05)


def test_model_loads_with_tip_spheres(walk):
    m = walk.mj_model
    assert walk.name == "gait2d_walk"
    assert abs(walk.body_weight - 74.5314 * 9.81) < 0.01          # same body as gait2d
    for s in ("r", "l"):
        for p in ("heel", "toe", "tip"):
            assert m.geom(f"{p}_{s}").type == mujoco.mjtGeom.mjGEOM_SPHERE
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.geom("heel_r").solref[0] < 0 and m.geom("heel_r").solref[1] < 0    # direct form
    assert np.allclose(m.geom("floor").solref, m.geom("heel_r").solref)


def test_quiet_standing_settles_on_heel_and_toe(walk, standing):
    t, z, touch = standing
    w = walk.body_weight
    late = t >= T_SETTLE
    final = touch[-1]
    assert np.all(final > 0.1 * w), final                       # heel and forefoot both loaded
    # settled: every sensor within 5 % of BW of its final value after 0.1 s, no lift-off
    assert np.max(np.abs(touch[late] - final)) < 0.05 * w
    assert np.all(touch[t >= 0.01] > 0)
    # no bounce: the pelvis never rises by more than 0.2 mm above its lowest point so far
    rise = z - np.minimum.accumulate(z)
    assert rise.max() < 2e-4, rise.max()


def test_grf_sums_to_body_weight_at_rest(walk, standing):
    t, z, touch = standing
    total = touch[t >= 0.4].sum(axis=1)
    assert np.all(np.abs(total / walk.body_weight - 1) < 0.02), (total.min(), total.max())


def test_drop_lands_without_rebound(walk, drop):
    t, z, touch = drop
    hit = np.argmax(touch.sum(axis=1) > 0)
    assert 0.08 < t[hit] < 0.12                    # free fall of 5 cm: sqrt(2 h / g) = 0.101 s
    after = z[hit:]
    rebound = np.max(after - np.minimum.accumulate(after))
    assert rebound < 5e-3, rebound                 # measured 4.0 mm
    assert abs(touch[-1].sum() / walk.body_weight - 1) < 0.03


def test_mjx_touch_matches_c(walk):
    """MJX (impl=jax, float32) forward at a loaded pose: heel/toe touch within 1 % of C, and
    the tendon lengths (iliopsoas wraps the pelvic-brim cylinder in MJX too) within 10 um."""
    import jax
    from mujoco import mjx
    m = walk.mj_model
    q = walk.stand_qpos.copy()
    q[walk.pelvis_qpos[1]] -= 0.014                # 15 mm deep: the raised tips touch too
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    assert d.ncon == 6                             # heel, ball, tip x 2: toe sensor = ball + tip
    dx = jax.jit(mjx.forward)(walk.mjx_model, mjx.put_data(m, mujoco.MjData(m), impl="jax").replace(qpos=q))
    c_touch = d.sensordata[np.r_[walk.heel_touch_adr, walk.toe_touch_adr]]
    x_touch = np.asarray(dx.sensordata)[np.r_[walk.heel_touch_adr, walk.toe_touch_adr]]
    assert np.all(c_touch > 100)
    np.testing.assert_allclose(x_touch, c_touch, rtol=0.01)
    np.testing.assert_allclose(np.asarray(dx.ten_length), d.ten_length, atol=1e-5)


def test_foot_rolls_heel_ball_tip(walk):
    """Sole geometry in the foot frame: flat foot stands on heel + ball (tip 1.2 cm up);
    pitching the foot heel-up moves the lowest point to the ball, and past ~15 deg to the
    toe tip (heel -> flat -> ball -> tip)."""
    m = walk.mj_model
    ids = [m.geom(f"{p}_r").id for p in ("heel", "toe", "tip")]
    pos, r = m.geom_pos[ids], m.geom_size[ids, 0]
    calcn_flat = 0.0        # feet are flat in the keyframe: sole line = calcn x axis here

    def bottoms(deg):       # heel-up pitch about the lateral axis (x forward, z up)
        t = np.radians(deg + calcn_flat)
        return pos[:, 2] * np.cos(t) - pos[:, 0] * np.sin(t) - r

    b0 = bottoms(0.0)
    assert abs(b0[0] - b0[1]) < 1e-6 and b0[2] - b0[1] > 0.01
    assert np.argmin(bottoms(8.0)) == 1
    assert np.argmin(bottoms(20.0)) == 2
    engage = min(a for a in np.arange(0, 30, 0.25) if bottoms(a)[2] <= bottoms(a)[1])
    assert 13.0 <= engage <= 17.0, engage
