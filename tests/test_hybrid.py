"""HybridController (CPG + reflex, thesis §5.4): the merge against its equation,
u = max(u_CPG, sens_sens * u_reflex) (and the "sum" option, the stance and MLR gates), each
part reading its parameters by name, and the architectures built as hybrids (phase4,
muscle8_reflex)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.body.model import body_facts
from mjxgait.core.params import ParamSpec
from mjxgait.core.types import Sensors
from mjxgait.spinal import cpg_networks, mlr, registry
from mjxgait.spinal.hybrid import HybridController
from mjxgait.spinal.network import make_network
from mjxgait.spinal.reflex import reflex_spec

BODY = body_facts("gait2d")
#: sens_sens ramps 0.3 -> 1 in 50 ms; theta_MLR = 5 clamps the CPGs for the first 0.1 s, then
#: releases them (0 from 0.15 s): the reflexes win while clamped, the CPGs after
MLR = mlr.MLRConfig(sens_sens=mlr.Schedule((0.0, 0.05), (0.3, 1.0), "linear"),
                    theta_mlr=mlr.Schedule((0.0, 0.1, 0.15), (5.0, 5.0, 0.0), "linear"))


def sensors(k):
    """A varying, plausible sensor stream (tick k): loads alternate between the feet."""
    ph = 0.05 * k
    return Sensors(
        muscle_length=jnp.full(18, 0.9) + 0.1 * jnp.sin(ph + jnp.arange(18)),
        muscle_velocity=0.2 * jnp.cos(ph + jnp.arange(18)),
        muscle_force=jnp.full(18, 0.3) + 0.2 * jnp.sin(ph - jnp.arange(18)),
        grf_heel=jnp.array([0.5 + 0.5 * jnp.sin(ph), 0.5 - 0.5 * jnp.sin(ph)]),
        grf_toe=jnp.array([0.3, 0.2]), trunk_angle=jnp.float32(0.05 * jnp.sin(ph)),
        trunk_angvel=jnp.float32(0.1), joint_angle=0.2 * jnp.sin(ph + jnp.arange(6)),
        joint_vel=jnp.zeros(6), pelvis_pos=jnp.array([0.0, 0.95]), pelvis_vel=jnp.array([1.0, 0.0]))


def run(ctrl, p, n=40, s=None):
    """n ticks -> list of (u, aux) as numpy."""
    st = ctrl.init(p)
    out = []
    step = jax.jit(ctrl.step)
    for k in range(n):
        st, u, aux = step(p, st, s or sensors(k), jnp.float32(k * ctrl.dt))
        out.append((np.asarray(u), jax.tree_util.tree_map(np.asarray, aux)))
    return out


def parts_run(h, p, n=40):
    """The CPG and the reflex controller run on their own parts of ``p``."""
    pc, pr = h.parts(p)
    return run(h.cpg, pc, n), run(h.reflex, pr, n)


@pytest.fixture(scope="module")
def phase4():
    return registry.make("phase4", dt=0.005, mlr=MLR, body=BODY)


def random_p(spec, seed):
    rng = np.random.default_rng(seed)
    lo, hi = spec.lower(False), spec.upper(False)
    return jnp.asarray(np.clip(spec.defaults() + 0.05 * (hi - lo) * rng.uniform(-1, 1, lo.shape), lo, hi), jnp.float32)


def test_phase4_is_the_network_plus_the_balance_reflexes(phase4):
    """Its parameters are the phase4 network's, then reflex_spec("reflex"), in that order
    (shipped parameter files are read by name; the order is the free vector's)."""
    assert isinstance(phase4, HybridController) and phase4.merge == "max" and phase4.gate == "none"
    net = make_network(cpg_networks.phase4())
    assert phase4.spec.names == net.spec.names + reflex_spec("reflex", body_weight=BODY.body_weight).names
    assert phase4.arch == "phase4" and phase4.cpg_names == ("hk", "ka")


def test_max_merge_is_the_thesis_equation(phase4):
    """u = max(u_CPG, sens_sens(t) u_reflex) per muscle and tick, exactly, with each part
    run alone on its own parameters; the aux carries both parts."""
    p = random_p(phase4.spec, 0)
    got = run(phase4, p)
    (cpg, ref) = parts_run(phase4, p)
    wins = np.zeros(2, int)                            # (reflex, CPG) larger, muscle-ticks
    for k, ((u, aux), (uc, _), (ur, raux)) in enumerate(zip(got, cpg, ref)):
        s = np.float32(MLR(k * phase4.dt).sens_sens)
        np.testing.assert_array_equal(u, np.maximum(uc, s * ur))
        np.testing.assert_array_equal(aux["u_cpg"], uc)
        np.testing.assert_array_equal(aux["u_reflex"], ur)
        np.testing.assert_array_equal(aux["reflex.stance"], raux["stance"])
        wins += np.sum(s * ur > uc), np.sum(uc > s * ur)
    assert np.all(wins > 20), wins                     # both sides win somewhere: not vacuous


def test_sum_merge_and_stance_gate(phase4):
    """merge="sum": u = clip(u_CPG + sens_sens u_reflex, 0, 1); gate="stance": each leg's
    reflex excitation times that leg's stance signal."""
    p = random_p(phase4.spec, 1)
    (cpg, ref) = parts_run(phase4, p, 12)
    h = HybridController(phase4.cpg, phase4.reflex, merge="sum", gate="stance")
    for k, ((u, aux), (uc, _), (ur, raux)) in enumerate(zip(run(h, p, 12), cpg, ref)):
        gated = ur * np.repeat(raux["stance"], 9)
        np.testing.assert_array_equal(aux["u_reflex"], gated)
        s = np.float32(MLR(k * h.dt).sens_sens)
        np.testing.assert_allclose(u, np.clip(uc + s * gated, 0.0, 1.0), rtol=0, atol=1e-7)


def test_validation(phase4):
    with pytest.raises(ValueError, match="merge"):
        HybridController(phase4.cpg, phase4.reflex, merge="min")
    with pytest.raises(ValueError, match="gate"):
        HybridController(phase4.cpg, phase4.reflex, gate="legs")
    with pytest.raises(ValueError, match="mlr_gate"):
        HybridController(phase4.cpg, phase4.reflex, mlr_gate="legs")


def test_parts_read_by_name_so_reordering_changes_nothing(phase4):
    p = jnp.asarray(phase4.spec.defaults())
    perm = np.random.default_rng(1).permutation(phase4.spec.n_all)
    shuffled = ParamSpec(tuple(phase4.spec.params[i] for i in perm))
    q = jnp.asarray(shuffled.defaults())
    pc, pr = phase4.parts(p)
    idx = np.asarray([shuffled.index(n) for n in phase4.spec.names])
    np.testing.assert_array_equal(np.asarray(q)[idx], np.asarray(p))      # same values by name
    np.testing.assert_array_equal(pc, p[: phase4.cpg.spec.n_all])
    np.testing.assert_array_equal(pr, p[phase4.cpg.spec.n_all:])


def test_network_reflex_option():
    """``reflex = true`` on another network merges the same balance reflexes; phase4 with
    ``reflex = false`` is the network alone."""
    m8 = registry.make("muscle8", {"reflex": True}, body=BODY)
    assert isinstance(m8, HybridController) and m8.cpg.arch == "muscle8"
    assert m8.spec.names[-len(m8.reflex.spec.names):] == m8.reflex.spec.names
    net = registry.make("phase4", {"reflex": False})
    assert not isinstance(net, HybridController) and net.spec.names == make_network(cpg_networks.phase4()).spec.names


def test_muscle8_reflex_from_config_and_stance_gate():
    """The config arch builds the 8-CPG network + gait reflexes (reflex.* names, the thesis's
    ungated max merge by default); with the stance gate a leg in the air gets no reflex
    excitation."""
    from mjxgait.scenario.config import ConfigError, load_config
    from mjxgait.scenario.experiment import make_controller_from_config
    ctrl = make_controller_from_config(load_config("human_walk_cpg"), BODY)
    names = ctrl.spec.names
    assert any(n.startswith("reflex.gh.") for n in names) and any(n.startswith("muscle.") for n in names)
    assert ctrl.gate == "none" and ctrl.merge == "max" and ctrl.cpg.arch == "muscle8"
    ctrl = make_controller_from_config(load_config("human_walk_cpg", ['controller.options.gate="stance"']), BODY)
    p = jnp.asarray(ctrl.spec.defaults())
    air = sensors(0)._replace(grf_heel=jnp.array([0.6, 0.0]), grf_toe=jnp.array([0.4, 0.0]))
    u_ref = run(ctrl, p, 6, air)[-1][1]["u_reflex"]            # past the longest (20 ms) delay
    assert np.all(u_ref[9:] == 0.0) and np.any(u_ref[:9] > 0.0)
    bad = load_config("human_walk_cpg", ['controller.options.gate="legs"'])
    with pytest.raises(ConfigError, match="gate"):
        make_controller_from_config(bad, BODY)


def _gait_hybrid(mlr_gate, theta_mlr):
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import make_controller_from_config
    cfg = load_config("human_walk_cpg", [f'controller.options.mlr_gate="{mlr_gate}"',
                                         f"mlr.schedules={{theta_mlr = {theta_mlr}}}"])
    return make_controller_from_config(cfg, BODY)


def _gait_run(ctrl, n=12, s=None):
    out = run(ctrl, jnp.asarray(ctrl.spec.defaults()), n, s)
    return [(u, aux["u_reflex"], aux["reflex.stance"]) for u, aux in out]


def test_mlr_gate_changes_nothing_while_walking():
    """theta_MLR = 0: the swing and all gates leave every excitation bit-identical."""
    ref = _gait_run(_gait_hybrid("none", 0.0))
    for g in ("swing", "all"):
        for (u0, r0, _), (u1, r1, _) in zip(ref, _gait_run(_gait_hybrid(g, 0.0))):
            np.testing.assert_array_equal(u0, u1)
            np.testing.assert_array_equal(r0, r1)


def test_mlr_gate_at_freezing_theta():
    """theta_MLR = 5 (drive 0): "all" silences every reflex, "swing" each leg in proportion to
    its swing share (1 - stance), "none" leaves the reflexes as they are."""
    from mjxgait.spinal.hybrid import mlr_drive
    assert float(mlr_drive(0.0)) == 1.0 and float(mlr_drive(5.0)) == 0.0
    assert float(mlr_drive(2.5)) == pytest.approx(0.5) and float(mlr_drive(-1.0)) == 1.0
    # right foot loaded, left in the air
    s = sensors(0)._replace(grf_heel=jnp.array([0.6, 0.0]), grf_toe=jnp.array([0.4, 0.0]))
    free = _gait_run(_gait_hybrid("none", 5.0), s=s)[-1]
    allg = _gait_run(_gait_hybrid("all", 5.0), s=s)[-1]
    sw = _gait_run(_gait_hybrid("swing", 5.0), s=s)[-1]
    assert np.all(allg[1] == 0.0) and np.any(free[1] > 0.0)
    stance = free[2]
    assert stance[0] > 0.99 and stance[1] < 0.01
    np.testing.assert_allclose(sw[1][:9], free[1][:9] * stance[0], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(sw[1][9:], free[1][9:] * stance[1], rtol=1e-6, atol=1e-7)
