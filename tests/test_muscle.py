"""The muscle protocol (mjxgait.body.muscle): De Groote 2016 curves against OpenSim 4.6's
own curve functions, tendon equilibrium at rest, zero activation, finite gradients, the
force-actuator model variant, and the rigid model left exactly as MuJoCo's muscles."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.body import model as mdl
from mjxgait.body.fibers import rigid_passive
from mjxgait.body import muscle as msl
from mjxgait.core.types import MUSCLE_NAMES

osim = pytest.importorskip("opensim")
SOL = msl.MuscleParams(*(jnp.asarray([v], jnp.float32) for v in (3549.0, 0.05, 0.25, 0.436332, 10.0, 0.049, 0.01)))


def test_curves_equal_opensim_degroote():
    m = osim.DeGrooteFregly2016Muscle()
    m.set_tendon_strain_at_one_norm_force(0.049)
    for lm in np.linspace(0.3, 1.8, 31):
        assert abs(float(msl.active_force_length(lm)) - m.calcActiveForceLengthMultiplier(lm)) < 2e-5
        assert abs(float(msl.passive_force_length(lm)) - m.calcPassiveForceMultiplier(lm)) < 1e-5
    for v in np.linspace(-1.0, 1.0, 21):
        assert abs(float(msl.force_velocity(v)) - m.calcForceVelocityMultiplier(v)) < 2e-5
    for lt in np.linspace(0.99, 1.06, 15):
        assert abs(float(msl.tendon_force_length(lt)) - m.calcTendonForceMultiplier(lt)) < 1e-5
    assert abs(float(msl.active_force_length(1.0)) - 1.0) < 1e-6 and abs(float(msl.force_velocity(0.0)) - 1.0) < 1e-6


@pytest.mark.parametrize("a", [0.0, 0.2, 1.0])
def test_static_equilibrium_tendon_equals_fibre_along_tendon(a):
    model = msl.Compliant()
    for lmt in (0.28, 0.30, 0.32):
        lmt_, a_ = jnp.asarray([lmt]), jnp.asarray([a])
        lm = model.init(SOL, lmt_, a_)
        ft, ff, _ = msl._forces(SOL, lm, jnp.zeros_like(lm), lmt_, a_)
        assert abs(float(ft[0] - ff[0])) < 1e-4          # normalised force
        assert 0.3 < float(lm[0]) / 0.05 < 1.8


def test_zero_activation_stays_finite_and_relaxes_at_1ms():
    """a = 0 while the MTU is cycled by +-3 cm at 2 Hz for 2 s at the 1-ms step: finite,
    and the tendon force follows the passive static equilibrium at each length (the small
    fibre damping adds < 3 % F_max at these speeds)."""
    model = msl.Compliant()
    step = jax.jit(lambda l, x: model.step(SOL, l, x[None], jnp.zeros(1), 1e-3))
    t = np.arange(1, 2001) * 1e-3
    lmt = 0.31 + 0.03 * np.sin(2 * np.pi * 2 * t)
    l = model.init(SOL, jnp.asarray(lmt[:1]), jnp.zeros(1))
    _, out = jax.lax.scan(step, l, jnp.asarray(lmt, jnp.float32))
    f = np.asarray(out.tendon_force)[:, 0]
    assert np.all(np.isfinite(f))
    lm_static = jax.vmap(lambda x: model.init(SOL, x[None], jnp.zeros(1)))(jnp.asarray(lmt, jnp.float32))
    f_static = jax.vmap(lambda l, x: model.output(SOL, l, jnp.zeros(1), x[None], jnp.zeros(1)).tendon_force)(
        lm_static, jnp.asarray(lmt, jnp.float32))
    err = np.abs(f - np.asarray(f_static).reshape(-1))
    assert np.max(err[100:]) < 0.03 * 3549.0 and np.max(f) > 0.3 * 3549.0     # the stretch loads it


def test_gradients_are_finite():
    model = msl.Compliant()
    l = model.init(SOL, jnp.asarray([0.30]), jnp.asarray([0.3]))

    def f(a, lmt):
        lm, o = model.step(SOL, l, lmt, a, 1e-3)
        return o.tendon_force.sum()

    ga, gl = jax.grad(f, argnums=(0, 1))(jnp.asarray([0.3]), jnp.asarray([0.301]))
    assert np.all(np.isfinite(ga)) and float(ga[0]) > 0      # more activation, more force
    assert np.all(np.isfinite(gl)) and float(gl[0]) > 0      # longer MTU, more force


def test_registry_and_names():
    assert set(msl.MUSCLE_MODELS) == {"rigid", "compliant"}
    assert msl.make_muscle_model("rigid").external is False
    with pytest.raises(ValueError, match="unknown muscle model"):
        msl.make_muscle_model("hill3")
    assert mdl.compliant_names(["soleus", "gastroc_l"]) == ("soleus_r", "gastroc_l", "soleus_l")   # model order
    assert mdl.compliant_names(["all"]) == MUSCLE_NAMES
    with pytest.raises(ValueError, match="unknown muscle"):
        mdl.compliant_names(["solues"])


def test_rigid_model_is_the_file_and_compliant_adds_force_actuators():
    rigid = mdl.load_model("gait2d")
    assert rigid.mj_model.nu == 18 and len(rigid.compliant) == 0
    np.testing.assert_array_equal(rigid.muscle_force_ids, rigid.muscle_actuator_ids)
    comp = mdl.load_model("gait2d", muscle_model="compliant", compliant=("soleus", "gastroc"))
    m = comp.mj_model
    assert m.nu == 22 and len(comp.compliant) == 4
    for i in comp.compliant:                     # the muscle keeps its activation dynamics, no force
        a = comp.muscle_actuator_ids[i]
        assert m.actuator_dyntype[a] == rigid.mj_model.actuator_dyntype[a] and m.actuator_gainprm[a, 0] == 0
    np.testing.assert_array_equal(comp.muscle_act_adr, rigid.muscle_act_adr)
    np.testing.assert_allclose(comp.lopt, rigid.lopt)
    np.testing.assert_allclose(comp.muscle_params.lslack / comp.muscle_params.lopt, [6.5, 5.0, 6.5, 5.0], rtol=0.01)
    # a 10-N tendon force command reaches the joints as -moment * force
    d = mujoco_data(comp)
    fid = comp.compliant_force_ids[0]
    d.ctrl[fid] = -10.0
    import mujoco
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force[fid], -10.0)


def mujoco_data(gm):
    import mujoco
    d = mujoco.MjData(gm.mj_model)
    d.qpos[:] = gm.stand_qpos
    return d


def test_config_choices_are_the_registry():
    """``muscle.model`` is validated before jax is imported, so the config keeps the names;
    they must be the registry's."""
    from mjxgait.scenario.config import CHOICES
    assert tuple(CHOICES["muscle.model"]) == tuple(msl.MUSCLE_MODELS)


def test_rigid_passive_force_is_mujocos():
    """The energy model's passive part of a rigid muscle equals MuJoCo's own force at zero
    activation (``mju_muscleBias``) over poses that stretch the muscles."""
    import mujoco
    gm = mdl.load_model("gait2d")
    m, d = gm.mj_model, mujoco.MjData(gm.mj_model)
    checked = 0
    for hip, knee, ankle in [(0.0, -0.1, 0.1), (1.2, -0.1, 0.4), (-0.5, -1.8, -0.6), (0.9, -2.0, 0.5)]:
        d.qpos[:] = gm.stand_qpos
        for name, v in (("hip_r", hip), ("knee_r", knee), ("ankle_r", ankle)):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = v
        d.act[:] = 0.0
        mujoco.mj_forward(m, d)
        a = gm.muscle_actuator_ids
        lmn = (d.actuator_length[a] - gm.lslack) / gm.lopt
        np.testing.assert_allclose(np.asarray(rigid_passive(gm, jnp.asarray(lmn))), -d.actuator_force[a],
                                   rtol=1e-4, atol=1e-3)
        checked += int(np.sum(-d.actuator_force[a] > 1.0))
    assert checked >= 3                                  # some muscles were really stretched


def test_config_choices_of_muscle_model_are_the_registry():
    """``muscle.model`` accepts exactly :data:`MUSCLE_MODELS`' names (read from its source, so
    that a new model is one class plus one registry line), and refuses others by name."""
    from mjxgait.body.muscle import MUSCLE_MODELS
    from mjxgait.scenario import config
    assert config.MUSCLE_MODEL_NAMES == tuple(MUSCLE_MODELS) == config.CHOICES["muscle.model"]
    with pytest.raises(config.ConfigError, match="muscle.model"):
        config.load_config(None, ["muscle.model=springy"])
