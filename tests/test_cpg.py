"""CPG unit (RG -> PF -> MN with afferents) and MLR schedules."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.spinal import mlr
from mjxgait.spinal.cpg import CPGDef, Link, cpg_layers, cpg_param_entries, cpg_sensory
from mjxgait.core.params import ParamSpec
from mjxgait.core.types import MUSCLES_PER_LEG, Sensors

MIDX = {m: i for i, m in enumerate(MUSCLES_PER_LEG)}
CDEF = CPGDef("knee", ("gastroc", "bifemsh"), ("vasti",),
              pf_f=(Link("GF", "pf.w_gf"), Link("ia:hip2:F", "pf.w_sh2kf")),
              pf_e=(Link("ia:hip2:F", "pf.w_sh2ke", -1.0),), afferents=("ia", "ib", "ii"),
              defaults=(("pf.alpha", 10.0), ("pf.theta", 0.5), ("mn.alpha", 10.0), ("mn.theta", 0.5),
                        ("mn.w_pf", 1.0), ("mn.w_pe", 1.0), ("mn.w_ia", 2.0), ("mn.w_ib", 2.0),
                        ("mn.w_ii", 2.0), ("pf.w_gf", 3.0), ("pf.w_sh2kf", 3.0), ("pf.w_sh2ke", 3.0)))
SPEC = ParamSpec(tuple(cpg_param_entries(CDEF)))


def getter(**over):
    p = jnp.asarray(SPEC.with_defaults({f"knee.{k}": v for k, v in over.items()}).defaults())
    return lambda n: p[SPEC.index(n)]


def sensors(vel=0.0, force=0.0, length=0.0, which="gastroc"):
    v, F, L = (np.zeros(18, np.float32) for _ in range(3))
    i = MIDX[which]
    v[i], F[i], L[i] = vel, force, length
    z2 = jnp.zeros(2)
    return Sensors(jnp.asarray(L), jnp.asarray(v), jnp.asarray(F), z2, z2, jnp.float32(0), jnp.float32(0),
                   jnp.zeros(6), jnp.zeros(6), z2, z2)


def layers(g, s, rg=(0.6, 0.6), ext=None, theta_mlr=0.0):
    own = cpg_sensory(CDEF, g, MIDX, s)
    ext = ext or {"GF": jnp.zeros(2), "ia:hip2:F": jnp.zeros(2)}
    rg = jnp.tile(jnp.asarray(rg, jnp.float32), (2, 1))
    return cpg_layers(CDEF, g, rg, ext, own, 1.0, theta_mlr)


def test_param_entries_and_names():
    names = SPEC.names
    assert "knee.pf.w_sh2kf" in names and "knee.sn_ii.alpha" in names
    assert len(set(names)) == len(names)
    with pytest.raises(ValueError):
        cpg_param_entries(CPGDef("x", ("tib_ant",), ("soleus",), defaults=(("pf.nope", 1.0),)))


def test_ia_excites_own_mn_and_ib_ii_act_across():
    g = getter(**{"mn.theta": 0.2})
    lay = lambda s: layers(g, s, rg=(1.5, 1.6))       # both MNs mid-range at rest
    _, mn0 = lay(sensors())
    assert 0.2 < float(mn0[0, 0]) < 0.8 and 0.2 < float(mn0[0, 1]) < 0.8
    _, mn_ia = lay(sensors(vel=5.0))            # gastroc (flexor sensing muscle) stretched fast
    assert float(mn_ia[0, 0]) > float(mn0[0, 0]) + 0.1  # own (flexor) MN up
    assert abs(float(mn_ia[0, 1]) - float(mn0[0, 1])) < 1e-6
    _, mn_sh = lay(sensors(vel=-5.0))           # shortening: Ia = max(0, v) = 0
    np.testing.assert_allclose(mn_sh, mn0, atol=1e-7)
    _, mn_ib = lay(sensors(force=2.0))          # flexor force inhibits the extensor MN
    assert float(mn_ib[0, 1]) < float(mn0[0, 1]) - 0.1
    _, mn_ii = lay(sensors(length=3.0))         # flexor length excites the extensor MN
    assert float(mn_ii[0, 1]) > float(mn0[0, 1]) + 0.1
    _, mn_ext = lay(sensors(force=2.0, which="vasti"))   # extensor force inhibits flexor MN
    assert float(mn_ext[0, 0]) < float(mn0[0, 0]) - 0.1


def test_pf_links_signs_and_legs_independent():
    g = getter()
    base, _ = layers(g, sensors())
    ext = {"GF": jnp.array([1.0, 0.0]), "ia:hip2:F": jnp.array([0.0, 1.0])}
    pf_, _ = layers(g, sensors(), ext=ext)
    assert float(pf_[0, 0]) > float(base[0, 0]) + 0.1       # right toe -> right flexor PF up
    assert abs(float(pf_[0, 1]) - float(base[0, 1])) < 1e-6
    assert float(pf_[1, 0]) > float(base[1, 0]) + 0.1       # left SH2 excites flexor PF
    assert float(pf_[1, 1]) < float(base[1, 1]) - 0.1       # and inhibits extensor PF


def test_theta_mlr_clamps_and_mn_in_unit_interval():
    g = getter(**{"mn.theta": 0.3})
    pf_on, mn_on = layers(g, sensors(), rg=(3.0, -3.0))
    pf_off, mn_off = layers(g, sensors(), rg=(3.0, -3.0), theta_mlr=5.0)
    assert float(pf_on[0, 0]) > 0.9 and float(pf_off.max()) < 1e-6
    assert float(mn_off.max()) < float(mn_on.max())
    for m in (mn_on, mn_off):
        assert float(m.min()) >= 0.0 and float(m.max()) <= 1.0


def test_angle_afferent_limits_joint():
    c = CPGDef("hip", ("iliopsoas",), ("glut_max",), afferents=("angle",), joint="hip",
               defaults=(("mn.w_angle", 2.0), ("mn.theta", 0.2), ("mn.w_pf", 1.0), ("mn.w_pe", 1.0)))
    spec = ParamSpec(tuple(cpg_param_entries(c)))
    p = jnp.asarray(spec.defaults())
    g = lambda n: p[spec.index(n)]
    def run(q):
        s = sensors()._replace(joint_angle=jnp.array([q, 0, 0, -q, 0, 0], jnp.float32))
        own = cpg_sensory(c, g, MIDX, s)
        return cpg_layers(c, g, jnp.full((2, 2), 3.0), {}, own, 1.0, 0.0)[1]
    m0, m = run(0.0), run(1.0)                 # right hip flexed beyond 0.5 rad, left extended
    assert float(m[0, 0]) < float(m0[0, 0]) - 0.1 and abs(float(m[0, 1] - m0[0, 1])) < 1e-3
    assert float(m[1, 1]) < float(m0[1, 1]) - 0.1 and abs(float(m[1, 0] - m0[1, 0])) < 1e-3


# -- MLR -------------------------------------------------------------------------------------
def test_schedules_step_and_linear():
    s = mlr.Schedule.from_config([[0, 1.0], [2, 3.0], [4, 0.0]])
    f = jax.jit(s)
    np.testing.assert_allclose([float(f(t)) for t in (-1, 0, 1.99, 2.0, 3, 4, 10)], [1, 1, 1, 3, 3, 0, 0])
    lin = mlr.Schedule.from_config({"points": [[0, 0.0], [2, 4.0]], "mode": "linear"})
    np.testing.assert_allclose([float(lin(t)) for t in (-1, 1, 2, 5)], [0, 2, 4, 4])
    assert float(mlr.Schedule.from_config(7)(123.0)) == 7
    for bad in ([[1, 0], [0, 1]], "x", {"points": [[0, 1]], "typo": 1}, {"points": [[0, 1]], "mode": "cubic"}):
        with pytest.raises(ValueError):
            mlr.Schedule.from_config(bad)


def test_thesis_scenarios():
    fog = mlr.freezing_of_gait()                               # §5.3.3
    assert [float(fog(t).theta_mlr) for t in (2.9, 3.0, 6.9, 7.0)] == [0, 5, 5, 0]
    gi = mlr.gait_initiation()                                 # §5.4
    assert float(gi(0.5).theta_mlr) == 5 and float(gi(2.0).theta_mlr) == 0
    assert float(gi(2.0).sens_sens) < float(gi(0.5).sens_sens)
    sj = mlr.sigma_step_single_joint()                         # §5.1.2
    assert float(sj(29.9).sigma_s) == 75 and float(sj(30.0).sigma_s) == 21
    j6 = mlr.sigma_square_joint6()                             # §5.2.2
    assert [float(j6(t).sigma_s) for t in (5, 15, 25)] == [30, 50, 30]
    over = j6.with_sigma_s(40.0)                               # constant override replaces it
    assert [float(over(t).sigma_s) for t in (5, 15, 25)] == [40, 40, 40]
    assert mlr.MLRConfig()(1.0).sigma_s is None
    cfg = mlr.MLRConfig.from_dict({"theta_mlr": [[0, 0], [3, 5], [7, 0]], "sigma_s": 30, "f_inj": 0.8})
    assert float(cfg(4.0).theta_mlr) == 5 and float(cfg(4.0).sigma_s) == 30 and cfg.f_inj == 0.8
    with pytest.raises(ValueError):
        mlr.MLRConfig.from_dict({"theta": 1})
    hash(cfg)                                                  # closable by jit
