"""SCONE's gait-state controller (mjxgait/spinal/scone_gait.py, scone_states.py,
scone_table.py) on hand-built sensors, tick by tick (no MJX): each SCONE reflex type's sign
and exact delay, the conditional reflex's suppression rule, the gait-state transitions of
GaitStateController.cpp on synthetic load and position inputs, the gating of the reflexes by
state, the names of the spec against the .par's, and the muscle-name map. One small jit per controller (a scan of its step)."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.body.model import body_facts
from mjxgait.core.errors import ConfigError
from mjxgait.core.types import MUSCLES_PER_LEG, Sensors
from mjxgait.spinal import registry
from mjxgait.spinal import scone_gait as sg
from mjxgait.spinal import scone_states as ss
from mjxgait.spinal import scone_table as st

DT = 0.005                       # 20 ms = 4 ticks, 10 ms = 2, 5 ms = 1
BODY = body_facts("gait2d")
GEO = dict(knee_in_femur=BODY.knee_in_femur, ankle_in_tibia=BODY.ankle_in_tibia, hip_from_com=BODY.hip_from_com)
CTRL = sg.SconeGaitController(dt=DT, **GEO)
SPEC = CTRL.spec
E, LS, LO, SW, LD, UNK = ss.EARLY, ss.LATE, ss.LIFTOFF, ss.SWING, ss.LANDING, ss.UNKNOWN

#: the 29 controller lines of SCONE's 2846_0.518_0.517.par (f0914m.GH2010v7.S10CW.D10), in
#: file order: the names this controller's free parameters must map to, one to one.
PAR_NAMES = (
    "stance_load_threshold", "S11111.tib_ant.KL", "S11111.tib_ant.L0", "S11111.tib_ant-soleus.KF",
    "S00111.soleus.KF", "S00111.gastroc.KF", "S00011.vasti.KF", "S00011.vasti.C0",
    "S00011.vasti-knee_angle.pos_max", "S00011.hamstrings-pelvis_tilt.KP",
    "S00011.hamstrings-pelvis_tilt.KV", "S00011.hamstrings-pelvis_tilt.C0",
    "S00011.glut_max-pelvis_tilt.KP", "S00011.glut_max-pelvis_tilt.KV", "S00011.glut_max-pelvis_tilt.C0",
    "S00011.iliopsoas-pelvis_tilt.KP", "S00011.iliopsoas-pelvis_tilt.KV", "S00011.iliopsoas-pelvis_tilt.C0",
    "S00100.iliopsoas.C0", "S00100.glut_max.C0", "S11000.iliopsoas.KL", "S11000.iliopsoas.L0",
    "S11000.iliopsoas-pelvis_tilt.P0", "S11000.iliopsoas-pelvis_tilt.KP", "S11000.iliopsoas-pelvis_tilt.KV",
    "S11000.iliopsoas-hamstrings.KL", "S11000.iliopsoas-hamstrings.L0", "S11000.hamstrings.KF",
    "S11000.glut_max.KF",
)


def idx(muscle: str, leg: int = 0, muscles=MUSCLES_PER_LEG) -> int:
    return leg * len(muscles) + muscles.index(muscle)


def sens(load=(1.0, 1.0), L=None, F=None, V=None, trunk=0.105, dtrunk=0.0, joints=None,
         jvel=None, muscles=MUSCLES_PER_LEG) -> Sensors:
    """Both legs alike unless a key is "name_r"/"name_l". Defaults: every fibre length
    0.5 l_opt, forces and velocities 0, trunk at SCONE's P0 (tilt -0.105), hips 0, knees
    -0.5 (flexed, inside the vasti range), ankles 0: both feet behind the pelvis COM."""
    nm = len(muscles)
    arr = {"L": np.full(2 * nm, 0.5, np.float32), "F": np.zeros(2 * nm, np.float32),
           "V": np.zeros(2 * nm, np.float32)}
    for key, d in (("L", L), ("F", F), ("V", V)):
        for k, v in (d or {}).items():
            legs = (0,) if k.endswith("_r") else (1,) if k.endswith("_l") else (0, 1)
            for leg in legs:
                arr[key][idx(k.removesuffix("_r").removesuffix("_l"), leg, muscles)] = v
    ja = np.array([0.0, -0.5, 0.0] * 2, np.float32) if joints is None else np.asarray(joints, np.float32)
    jv = np.zeros(6, np.float32) if jvel is None else np.asarray(jvel, np.float32)
    g = np.asarray(load, np.float32)
    return Sensors(jnp.asarray(arr["L"]), jnp.asarray(arr["V"]), jnp.asarray(arr["F"]),
                   jnp.asarray(g * 0.4), jnp.asarray(g * 0.6), jnp.float32(trunk), jnp.float32(dtrunk),
                   jnp.asarray(ja), jnp.asarray(jv), jnp.array([0.0, 0.9]), jnp.array([1.2, 0.0]))


@functools.lru_cache(maxsize=None)
def _runner(ctrl):
    def f(p, seq):
        def body(st, s):
            st, u, aux = ctrl.step(p, st, s, 0.0)
            return st, (u, aux)
        return jax.lax.scan(body, ctrl.init(p), seq)[1]
    return jax.jit(f)


def run(seq, ctrl=CTRL, **over):
    """u (T, 2 nm) and aux of ``ctrl`` over the sensor list ``seq``; ``over``: SCONE .par
    names -> values on top of the defaults."""
    p = ctrl.spec.defaults().copy()
    for k, v in over.items():
        p[ctrl.spec.index(st.spec_name(k))] = v
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *seq)
    u, aux = _runner(ctrl)(jnp.asarray(p), stacked)
    return np.asarray(u), jax.tree_util.tree_map(np.asarray, aux)


def P(name: str) -> float:
    return float(SPEC.params[SPEC.index(st.spec_name(name))].default)


def step_at(n0: int, before: Sensors, after: Sensors, n: int = 12) -> list:
    return [before] * n0 + [after] * (n - n0)


# -- names --------------------------------------------------------------------------------------
def test_spec_names_are_the_par_names():
    assert tuple(st.par_name(n) for n in SPEC.free_names) == PAR_NAMES
    assert SPEC.n_free == 29 and SPEC.n_all == 35
    fixed = {st.par_name(n): SPEC.params[SPEC.index(n)].default for n in SPEC.names
             if not SPEC.params[SPEC.index(n)].free}
    assert fixed == {"landing_threshold": 0.0, "late_stance_threshold": 0.0, "liftoff_threshold": -1.0,
                     "S00011.hamstrings-pelvis_tilt.P0": -0.105, "S00011.glut_max-pelvis_tilt.P0": -0.105,
                     "S00011.iliopsoas-pelvis_tilt.P0": -0.105}
    assert all(st.spec_name(st.par_name(n)) == n for n in SPEC.names)
    assert st.state_mask_name("EarlyStance LateStance") == "S00011"
    assert st.state_mask_name("Swing Landing") == "S11000"
    assert st.state_mask_name("Liftoff") == "S00100"
    assert st.parse_scone_value("~-0.175<-1,0>") == (-0.175, -1.0, 0.0, True)
    assert st.parse_scone_value("-0.105")[::3] == (-0.105, False)


# -- reflex types: sign and delay -------------------------------------------------------------
def test_length_reflex_excites_above_L0_after_exactly_its_delay():
    """MuscleReflex tib_ant KL > 0: u = KL (L - L0) at t - 20 ms (4 ticks), in every state."""
    n0, L = 3, 1.0
    u, aux = run(step_at(n0, sens(), sens(L={"tib_ant": L})))
    ta = u[:, idx("tib_ant")]
    assert np.all(aux["gait_state"] == LS)
    want = P("S11111.tib_ant.KL") * (L - P("S11111.tib_ant.L0"))
    assert want > 0.1
    np.testing.assert_array_equal(ta[:n0 + 4], 0.0)           # L = 0.5 < L0: clipped at 0 before
    np.testing.assert_allclose(ta[n0 + 4:], want, rtol=1e-6)
    np.testing.assert_allclose(u[:, idx("tib_ant", 1)], ta, rtol=1e-6)   # symmetric legs
    # a negative gain inhibits instead
    u2, _ = run(step_at(n0, sens(), sens(L={"tib_ant": L})), **{"S11111.tib_ant.KL": -1.1})
    np.testing.assert_allclose(u2[:n0 + 4, idx("tib_ant")], -1.1 * (0.5 - P("S11111.tib_ant.L0")), rtol=1e-6)
    np.testing.assert_array_equal(u2[n0 + 4:, idx("tib_ant")], 0.0)


def test_length_term_is_not_rectified():
    """allow_neg_L = 1 (MuscleReflex.cpp:35): below L0 the length term subtracts from the
    other inputs of the target (GH2010's [.]+ would not)."""
    F, L = 0.4, 0.61
    u, _ = run([sens(F={"soleus": F}, L={"tib_ant": L})] * 6, **{"S11111.tib_ant-soleus.KF": 0.5})
    want = P("S11111.tib_ant.KL") * (L - P("S11111.tib_ant.L0")) + 0.5 * F
    assert 0.0 < want < 0.5 * F
    np.testing.assert_allclose(u[-1, idx("tib_ant")], want, rtol=1e-5)


def test_force_reflexes_sign_and_delay():
    """soleus KF > 0 excites soleus, tib_ant-soleus KF < 0 inhibits tib_ant, both from
    F_soleus at t - 20 ms; the TA length term holds TA above 0 to show the inhibition."""
    n0, F = 2, 0.5
    before = sens(L={"tib_ant": 1.2})
    u, _ = run(step_at(n0, before, sens(L={"tib_ant": 1.2}, F={"soleus": F})))
    sol, ta = u[:, idx("soleus")], u[:, idx("tib_ant")]
    np.testing.assert_array_equal(sol[:n0 + 4], 0.0)
    np.testing.assert_allclose(sol[n0 + 4:], P("S00111.soleus.KF") * F, rtol=1e-6)
    ta0 = P("S11111.tib_ant.KL") * (1.2 - P("S11111.tib_ant.L0"))
    np.testing.assert_allclose(ta[:n0 + 4], ta0, rtol=1e-6)
    np.testing.assert_allclose(ta[n0 + 4:], ta0 + P("S11111.tib_ant-soleus.KF") * F, rtol=1e-5)
    assert ta[-1] < ta[0]


def test_swing_force_reflex_5ms():
    """Swing (no load): hamstrings KF F_ham at t - 5 ms (1 tick); soleus has no swing reflex."""
    n0, F = 3, 0.6
    off = (0.0, 0.0)
    u, aux = run(step_at(n0, sens(load=off), sens(load=off, F={"hamstrings": F, "soleus": 1.0})))
    assert np.all(aux["gait_state"] == SW)
    ham = u[:, idx("hamstrings")]
    np.testing.assert_array_equal(ham[:n0 + 1], 0.0)
    np.testing.assert_allclose(ham[n0 + 1:], P("S11000.hamstrings.KF") * F, rtol=1e-6)
    np.testing.assert_array_equal(u[:, idx("soleus")], 0.0)


def test_dof_reflex_on_pelvis_tilt():
    """DofReflex u = C0 + KP (P0 - tilt) + KV (0 - dtilt), tilt = -trunk lean, 5 ms: leaning
    forward beyond P0 excites hamstrings and glut_max (KP > 0), leaning back excites
    iliopsoas (KP < 0); a forward lean rate adds KV."""
    n0, d = 2, 0.1
    u, _ = run(step_at(n0, sens(), sens(trunk=0.105 + d)))      # tilt -0.105 -> -0.205
    for m in ("hamstrings", "glut_max"):
        pre = f"S00011.{m}-pelvis_tilt"
        x = u[:, idx(m)]
        np.testing.assert_allclose(x[:n0 + 1], P(f"{pre}.C0"), rtol=1e-6)
        np.testing.assert_allclose(x[n0 + 1:], P(f"{pre}.C0") + P(f"{pre}.KP") * d, rtol=1e-5)
    u, _ = run(step_at(n0, sens(), sens(trunk=0.105 - d)))      # leaning back
    pre = "S00011.iliopsoas-pelvis_tilt"
    x = u[:, idx("iliopsoas")]
    np.testing.assert_allclose(x[:n0 + 1], P(f"{pre}.C0"), rtol=1e-6)
    np.testing.assert_allclose(x[n0 + 1:], P(f"{pre}.C0") + P(f"{pre}.KP") * -d, rtol=1e-5)
    assert x[-1] > x[0]
    u, _ = run(step_at(n0, sens(), sens(dtrunk=0.4)))           # d tilt/dt = -0.4
    pre = "S00011.hamstrings-pelvis_tilt"
    np.testing.assert_allclose(u[n0 + 1:, idx("hamstrings")], P(f"{pre}.C0") + P(f"{pre}.KV") * 0.4, rtol=1e-5)
    np.testing.assert_allclose(u[:n0 + 1, idx("hamstrings")], P(f"{pre}.C0"), rtol=1e-6)


@pytest.mark.parametrize("knee, knee_vel, suppressed", [
    (-0.5, 1.0, False),       # inside [-inf, pos_max]
    (-0.1, 1.0, True),        # beyond pos_max and extending further
    (-0.1, 0.0, True),        # std::signbit(0) is false: counts as extending
    (-0.1, -1.0, False),      # beyond pos_max but flexing back
])
def test_conditional_vasti_reflex(knee, knee_vel, suppressed):
    """ConditionalMuscleReflex vasti: C0 + KF F, or C0 alone while the knee (10 ms ago) is
    above pos_max and its velocity is not negative."""
    F = 0.5
    j, jv = [0.0, knee, 0.0] * 2, [0.0, knee_vel, 0.0] * 2
    u, _ = run([sens(F={"vasti": F}, joints=j, jvel=jv)] * 4)
    c0, kf = P("S00011.vasti.C0"), P("S00011.vasti.KF")
    np.testing.assert_allclose(u[-1, idx("vasti")], c0 if suppressed else c0 + kf * F, rtol=1e-6)


def test_conditional_uses_the_delayed_knee():
    """The condition reads the knee 10 ms (2 ticks) ago: a jump out of range suppresses the
    force term 2 ticks later, not at once."""
    F, n0 = 0.5, 3
    ok = sens(F={"vasti": F}, jvel=[0.0, 1.0, 0.0] * 2)
    out = sens(F={"vasti": F}, joints=[0.0, -0.1, 0.0] * 2, jvel=[0.0, 1.0, 0.0] * 2)
    u, _ = run(step_at(n0, ok, out))
    v = u[:, idx("vasti")]
    c0, kf = P("S00011.vasti.C0"), P("S00011.vasti.KF")
    np.testing.assert_allclose(v[:n0 + 2], c0 + kf * F, rtol=1e-6)
    np.testing.assert_allclose(v[n0 + 2:], c0, rtol=1e-6)


def test_delays_off_is_immediate():
    c = sg.SconeGaitController(dt=DT, delays=False, **GEO)
    u, _ = run(step_at(3, sens(), sens(F={"soleus": 0.5})), ctrl=c)
    np.testing.assert_allclose(u[3:, idx("soleus")], P("S00111.soleus.KF") * 0.5, rtol=1e-6)
    np.testing.assert_array_equal(u[:3, idx("soleus")], 0.0)


# -- gait states -------------------------------------------------------------------------------------
THR, LL = 0.2, 0.8


def upd(state, load, sag, **kw):
    out = ss.update_leg_states(jnp.asarray(state, jnp.int32), jnp.asarray(load, jnp.float32),
                               jnp.asarray(sag, jnp.float32), THR, THR, LL, **kw)
    return tuple(int(x) for x in np.asarray(out))


@pytest.mark.parametrize("state, load, sag, want, kw", [
    # Unknown (GaitStateController.cpp:157-173)
    ((UNK, UNK), (1.0, 0.0), (0.1, -0.1), (E, SW), {}),
    ((UNK, UNK), (1.0, 0.0), (-0.1, 0.1), (LS, LD), {}),
    ((UNK, UNK), (1.0, 1.0), (-0.1, 0.1), (LO, E), {}),          # loaded behind a loaded leg
    # EarlyStance (:175-182)
    ((E, LD), (1.0, 1.0), (0.0, 0.2), (LO, E), {}),              # other loaded and ahead -> Liftoff
    ((E, SW), (1.0, 0.0), (0.1, 0.2), (E, LD), {}),              # other ahead but not loaded
    ((E, SW), (1.0, 0.0), (-0.01, 0.2), (LS, LD), {}),           # behind the pelvis -> LateStance
    ((E, E), (1.0, 1.0), (0.05, 0.05), (E, E), {}),              # equal: neither is behind
    # LateStance (:184-191)
    ((LS, SW), (1.0, 0.0), (-0.3, -0.1), (LS, SW), {}),          # liftoff_threshold -1: no effect
    ((LS, SW), (1.0, 0.0), (-0.3, -0.1), (LO, SW), {"liftoff_thr": -0.3}),   # -0.3 < 0.8 * -0.3
    ((LS, E), (1.0, 1.0), (-0.3, 0.2), (LO, E), {}),
    # Liftoff (:193-197)
    ((LO, E), (0.5, 1.0), (-0.3, 0.2), (LO, E), {}),
    ((LO, E), (THR, 1.0), (-0.3, 0.2), (SW, E), {}),             # load <= swing threshold
    # Swing (:199-206)
    ((SW, E), (THR, 1.0), (0.1, 0.0), (LD, E), {}),              # load == threshold is not stance
    ((SW, LS), (1.0, 1.0), (0.1, 0.0), (E, LO), {}),             # loaded ahead -> EarlyStance
    ((SW, LS), (1.0, 1.0), (-0.1, 0.0), (SW, LS), {}),           # loaded behind the other: stays
    ((SW, LS), (0.0, 1.0), (-0.1, -0.3), (SW, LS), {}),
    # Landing (:208-212)
    ((LD, LS), (0.0, 1.0), (0.2, -0.3), (LD, LS), {}),
    ((LD, LS), (0.3, 1.0), (0.2, -0.3), (E, LO), {}),
    # thresholds in leg lengths
    ((SW, LS), (0.0, 1.0), (0.1, -0.3), (SW, LS), {"landing_thr": 0.2}),     # 0.1 < 0.8 * 0.2
    ((E, SW), (1.0, 0.0), (0.1, 0.2), (LS, LD), {"late_thr": 0.2}),       # 0.1 < 0.8 * 0.2
])
def test_state_transitions(state, load, sag, want, kw):
    assert upd(state, load, sag, **kw) == want


def test_one_gait_cycle():
    """A synthetic stride of the right leg: the five states in SCONE's order."""
    seq = [  # (load R, L), (sag R, L)
        ((1.0, 0.0), (0.2, -0.2)),     # heel strike ahead -> EarlyStance
        ((1.0, 0.0), (-0.05, 0.1)),    # passes under the pelvis -> LateStance
        ((1.0, 1.0), (-0.3, 0.25)),    # the other leg lands ahead -> Liftoff
        ((0.1, 1.0), (-0.3, 0.1)),     # unloaded -> Swing
        ((0.0, 1.0), (0.2, -0.1)),     # swings ahead of the pelvis -> Landing
        ((0.5, 1.0), (0.25, -0.3)),    # loaded -> EarlyStance
    ]
    s, got = (UNK, UNK), []
    for load, sag in seq:
        s = upd(s, load, sag)
        got.append(s[0])
    assert got == [E, LS, LO, SW, LD, E]


def test_states_gate_the_reflexes_in_the_controller():
    """Through the controller: a loaded leg drives soleus by its force, the unloaded one
    (Swing) does not; Liftoff applies its constants (iliopsoas C0 > 0)."""
    u, aux = run([sens(load=(1.0, 0.0), F={"soleus": 0.5})] * 6)
    assert tuple(aux["gait_state"][-1]) == (LS, SW)
    assert u[-1, idx("soleus", 0)] > 0.5 and u[-1, idx("soleus", 1)] == 0.0
    # both loaded, the left foot further forward: the right leg is behind -> Liftoff
    u, aux = run([sens(joints=[-0.2, -0.5, 0.0, 0.6, -0.5, 0.0])] * 3)
    assert tuple(aux["gait_state"][-1]) == (LO, E)
    np.testing.assert_allclose(u[-1, idx("iliopsoas", 0)], P("S00100.iliopsoas.C0"), rtol=1e-6)
    assert aux["sagittal_pos"][-1, 0] < aux["sagittal_pos"][-1, 1]


def test_sagittal_position_geometry():
    """x(ankle) - x(pelvis COM) from the chain, gait2d offsets: a flexed hip puts the foot
    ahead, a forward trunk lean at a fixed hip angle puts it behind."""
    s = sens(trunk=0.0, joints=[0.5, 0.0, 0.0, -0.3, 0.0, 0.0])
    x = np.asarray(ss.sagittal_positions(s, (0.0, -0.396), (0.0, -0.43), (0.0, -0.0661)))
    np.testing.assert_allclose(x, [0.826 * np.sin(0.5), 0.826 * np.sin(-0.3)], rtol=1e-5)
    lean = np.asarray(ss.sagittal_positions(sens(trunk=0.2, joints=[0.0] * 6), BODY.knee_in_femur,
                                            BODY.ankle_in_tibia, BODY.hip_from_com))
    np.testing.assert_allclose(lean, -(0.0661 + 0.396 + 0.43) * np.sin(0.2), rtol=1e-5)


# -- options and muscle names ----------------------------------------------------------------
def test_any_muscle_set_through_the_map():
    """Seven muscles per leg with other names, in another order, found through muscle_map."""
    ours = ("ta", "sol", "gas", "vas", "ilio", "glu", "ham")
    mmap = {"tib_ant": "ta", "soleus": "sol", "gastroc": "gas", "vasti": "vas", "iliopsoas": "ilio",
            "glut_max": "glu", "hamstrings": "ham"}
    c = registry.make("scone_gait", {"muscles": list(ours), "muscle_map": mmap}, dt=DT, body=BODY)
    u, _ = run([sens(muscles=ours, F={"sol": 0.5}, L={"ta": 1.0})] * 6, ctrl=c)
    assert u.shape == (6, 14)
    np.testing.assert_allclose(u[-1, idx("sol", 1, ours)], P("S00111.soleus.KF") * 0.5, rtol=1e-6)
    want_ta = P("S11111.tib_ant.KL") * (1.0 - P("S11111.tib_ant.L0")) + P("S11111.tib_ant-soleus.KF") * 0.5
    np.testing.assert_allclose(u[-1, idx("ta", 0, ours)], want_ta, rtol=1e-5)


@pytest.mark.parametrize("opts, match", [
    ({"gain": 1}, "takes only"),
    ({"muscles": ["hamstrings", "glut_max"]}, "no muscle for SCONE muscle"),
    ({"muscle_map": {"rectus": "rect_fem"}}, "unknown SCONE muscle"),
    ({"delays": "yes"}, "true/false"),
])
def test_bad_options(opts, match):
    with pytest.raises(ConfigError, match=match):
        registry.make("scone_gait", opts, dt=DT, body=BODY)


def test_reads_parameters_by_name():
    """Changing one .par value changes the one output it feeds."""
    seq = [sens(F={"gastroc": 0.5})] * 6
    u0, _ = run(seq)
    u1, _ = run(seq, **{"S00111.gastroc.KF": 0.2})
    diff = np.nonzero(~np.isclose(u0[-1], u1[-1]))[0].tolist()
    assert diff == [idx("gastroc", 0), idx("gastroc", 1)]
    np.testing.assert_allclose(u1[-1, idx("gastroc")], 0.1, rtol=1e-6)
