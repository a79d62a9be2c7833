"""Behaviour of the reflex balance controller (mjxgait/spinal/reflex.py) with hand-built sensors."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.body.model import body_facts
from mjxgait.spinal.neurons import ALPHA0, sn

from mjxgait.spinal import reflex as rx
from mjxgait.core.types import MUSCLE_NAMES, MUSCLES_PER_LEG, Sensors

BW = body_facts("gait2d").body_weight                           # 731.15 N
SPEC = rx.reflex_spec(body_weight=BW)
P0 = jnp.asarray(SPEC.defaults())
R = {g: MUSCLES_PER_LEG.index(m) for g, m in rx.GROUP_MUSCLE.items()}      # right leg index
L = {g: i + len(MUSCLES_PER_LEG) for g, i in R.items()}                    # left leg index


def sensors(**kw) -> Sensors:
    """Quiet standing: both feet loaded (0.25 BW heel + 0.25 BW toe), trunk at the target."""
    base = dict(
        muscle_length=jnp.full(18, 0.9), muscle_velocity=jnp.zeros(18),
        muscle_force=jnp.full(18, 0.2), grf_heel=jnp.full(2, 0.25), grf_toe=jnp.full(2, 0.25),
        trunk_angle=jnp.float32(SPEC.defaults()[SPEC.index("reflex.trunk.target")]),
        trunk_angvel=jnp.float32(0.0), joint_angle=jnp.zeros(6), joint_vel=jnp.zeros(6),
        pelvis_pos=jnp.array([0.0, 0.95]), pelvis_vel=jnp.zeros(2))
    base.update({k: jnp.asarray(v, jnp.float32) for k, v in kw.items()})
    return Sensors(**base)


@pytest.fixture(scope="module")
def drive():
    return jax.jit(lambda p, s: rx.reflex_drive(p, s)[0])


def test_group_mapping_is_data():
    assert set(rx.THESIS_GROUPS) <= set(rx.GROUP_MUSCLE)
    muscles = list(rx.GROUP_MUSCLE.values())
    assert len(set(muscles)) == len(muscles) == len(MUSCLES_PER_LEG)   # every muscle driven once
    assert rx.GROUP_MUSCLE["HFL"] == "iliopsoas" and rx.GROUP_MUSCLE["TA"] == "tib_ant"
    assert MUSCLE_NAMES[L["SOL"]] == "soleus_l"


def test_spec_names_defaults_bounds():
    spec = rx.reflex_spec("bal", body_weight=BW)
    assert spec.n_all == len(rx.PARAM_KEYS) and all(n.startswith("bal.") for n in spec.names)
    d = SPEC.defaults()
    assert np.all(SPEC.lower(False) <= d) and np.all(d <= SPEC.upper(False))
    assert d[SPEC.index("reflex.trunk.k_dt")] == pytest.approx(0.03)            # thesis §3.4.2.5
    assert d[SPEC.index("reflex.sn_fall.alpha")] == pytest.approx(51.184, rel=1e-4)  # Table B.2
    # Table B.2 SNG: alpha 0.03/N, theta0 0 -> threshold 6/0.03 = 200 N = 0.274 BW
    a = d[SPEC.index("reflex.sn_ground.alpha")]
    bw = BW
    assert ALPHA0 / a * bw == pytest.approx(200.0, rel=1e-4)
    assert float(sn(200.0 / bw, a, 0.0)) == pytest.approx(0.5, abs=1e-4)
    d2 = rx.reflex_spec(body_weight=2 * bw).defaults()              # the slope scales with it
    assert d2[SPEC.index("reflex.sn_ground.alpha")] == pytest.approx(2 * a, rel=1e-6)
    with pytest.raises(ValueError):
        rx.reflex_drive(P0[:-1], sensors())


def test_force_feedback_in_stance_not_in_swing(drive):
    dF = 0.3
    more = jnp.full(18, 0.2)
    for g in ("GLU", "VAS", "SOL", "GAS"):
        more = more.at[R[g]].add(dF).at[L[g]].add(dF)
    swing = dict(grf_heel=jnp.zeros(2), grf_toe=jnp.zeros(2))
    st0, st1 = drive(P0, sensors()), drive(P0, sensors(muscle_force=more))
    sw0, sw1 = drive(P0, sensors(**swing)), drive(P0, sensors(muscle_force=more, **swing))
    gains = {"GLU": "m1.glu_force", "VAS": "m1.vas_force", "SOL": "m1.sol_force", "GAS": "m1.gas_force"}
    for g, k in gains.items():
        G = float(P0[SPEC.index("reflex." + k)])
        for i in (R[g], L[g]):
            assert float(st1[i] - st0[i]) == pytest.approx(G * dF, rel=1e-3), g
            assert float(sw1[i] - sw0[i]) == pytest.approx(0.0, abs=1e-6), g
    # stance blend is smooth and monotone in the leg load
    loads = jnp.linspace(0.0, 0.2, 21)
    s = jax.vmap(lambda x: rx.stance_from_grf(P0, sensors(grf_heel=jnp.full(2, x), grf_toe=jnp.zeros(2))))(loads)
    s = np.asarray(s[:, 0])
    assert np.all(np.diff(s) >= 0) and np.any(np.diff(s) > 0) and s[0] == 0.0 and s[-1] == 1.0
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda p: jnp.sum(rx.stance_from_grf(
        p, sensors(grf_heel=jnp.full(2, 0.05), grf_toe=jnp.zeros(2)))))(P0))))


@pytest.mark.parametrize("lean", [0.02, -0.02])
def test_trunk_lean_drives_hip_muscles(drive, lean):
    tgt = float(P0[SPEC.index("reflex.trunk.target")])
    u0 = drive(P0, sensors())
    u = drive(P0, sensors(trunk_angle=tgt + lean))
    sign = np.sign(lean)
    for leg in (R, L):
        assert sign * float(u[leg["GLU"]] - u0[leg["GLU"]]) > 1e-3
        assert sign * float(u[leg["HAM"]] - u0[leg["HAM"]]) > 1e-3
        assert sign * float(u[leg["HFL"]] - u0[leg["HFL"]]) < -1e-3
    # the derivative term (K_dt * angular velocity) acts in the same direction
    ud = drive(P0, sensors(trunk_angvel=sign * 1.0))
    assert sign * float(ud[R["GLU"]] - u0[R["GLU"]]) > 1e-3
    # a leg without load does not take part in trunk balance (Song & Geyer M3)
    unloaded = dict(grf_heel=jnp.array([0.5, 0.0]), grf_toe=jnp.array([0.5, 0.0]))
    a, b = drive(P0, sensors(**unloaded)), drive(P0, sensors(trunk_angle=tgt + lean, **unloaded))
    assert float(b[L["GLU"]] - a[L["GLU"]]) == pytest.approx(0.0, abs=1e-6)
    assert abs(float(b[R["GLU"]] - a[R["GLU"]])) > 1e-3


def test_ta_stretch_and_sol_inhibition(drive):
    off = float(P0[SPEC.index("reflex.m5.ta_length_offset")])
    lens = jnp.linspace(off - 0.2, off + 0.4, 13)
    ta = jax.vmap(lambda x: drive(P0, sensors(muscle_length=jnp.full(18, x)))[R["TA"]])(lens)
    ta = np.asarray(ta)
    below, above = ta[lens <= off], ta[lens > off + 0.01]
    assert np.allclose(below, below[0], atol=1e-6)                   # no stretch, no reflex
    assert np.all(np.diff(above) > 0) and above[-1] > below[0] + 0.2
    stretched = jnp.full(18, off + 0.3)
    lo = drive(P0, sensors(muscle_length=stretched, muscle_force=jnp.full(18, 0.1)))
    hi = drive(P0, sensors(muscle_length=stretched, muscle_force=jnp.full(18, 0.4)))
    assert float(hi[R["TA"]]) < float(lo[R["TA"]]) - 0.05            # SOL -| TA in stance


def test_ground_and_fall_reflexes(drive):
    heel = drive(P0, sensors(grf_heel=jnp.full(2, 0.45), grf_toe=jnp.full(2, 0.05)))
    toe = drive(P0, sensors(grf_heel=jnp.full(2, 0.05), grf_toe=jnp.full(2, 0.45)))
    assert float(heel[R["HFL"]]) > float(toe[R["HFL"]]) + 0.05      # heel excites HFL
    assert float(toe[R["GLU"]]) > float(heel[R["GLU"]]) + 0.05      # toe excites, heel inhibits GLU
    assert float(toe[L["HAM"]]) > float(heel[L["HAM"]]) + 0.05
    fwd = drive(P0, sensors(trunk_angle=0.3))                       # falling forward: toe-standing
    back = drive(P0, sensors(trunk_angle=-0.3))
    assert float(fwd[R["SOL"]]) > float(back[R["SOL"]]) + 0.2
    assert float(back[R["TA"]]) > float(fwd[R["TA"]]) + 0.2


def test_outputs_bounded_for_random_sensors_and_params(drive):
    key = jax.random.PRNGKey(0)
    k = jax.random.split(key, 8)
    n = 256
    S = Sensors(
        muscle_length=jax.random.uniform(k[0], (n, 18), minval=-1.0, maxval=3.0),
        muscle_velocity=3 * jax.random.normal(k[1], (n, 18)),
        muscle_force=jax.random.uniform(k[2], (n, 18), maxval=5.0),
        grf_heel=jax.random.uniform(k[3], (n, 2), maxval=4.0),
        grf_toe=jax.random.uniform(k[4], (n, 2), maxval=4.0),
        trunk_angle=jax.random.normal(k[5], (n,)), trunk_angvel=10 * jax.random.normal(k[6], (n,)),
        joint_angle=jnp.zeros((n, 6)), joint_vel=jnp.zeros((n, 6)),
        pelvis_pos=jnp.zeros((n, 2)), pelvis_vel=jnp.zeros((n, 2)))
    P = jax.random.uniform(k[7], (n, SPEC.n_all), minval=SPEC.lower(False), maxval=SPEC.upper(False))
    u = np.asarray(jax.vmap(drive)(P, S))
    assert u.shape == (n, 18) and np.all(np.isfinite(u))
    assert u.max() == 1.0 and u.min() == 0.0                         # the clip is reached both ways


@pytest.fixture(scope="module")
def ctrl():
    return rx.ReflexController(rx.reflex_spec(ta_length_max=rx.STANDING_TA_LENGTH_MAX, body_weight=BW), dt=0.005)


@pytest.fixture(scope="module")
def run_ticks(ctrl):
    """Jitted scan of ctrl.step over a (T, ...) stack of Sensors -> (T, 18) excitations."""
    def run(p, S):
        def tick(st, s):
            st, u, aux = ctrl.step(p, st, s, 0.0)
            return st, u
        return jax.lax.scan(tick, ctrl.init(p), S)[1]
    return jax.jit(run)


def _stack(seq):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *seq)


def test_loop_delays(ctrl, run_ticks):
    assert ctrl.ticks[R["GLU"]] == 1 and ctrl.ticks[R["VAS"]] == 2 and ctrl.ticks[R["SOL"]] == 4
    hash(ctrl)                                                       # static for jit / lru_cache
    T, k0 = 14, 6                                                    # k0 > longest delay
    step_f = [sensors(muscle_force=jnp.full(18, 0.2 if t < k0 else 0.5)) for t in range(T)]
    u = np.asarray(run_ticks(P0, _stack(step_f)))
    for g in ("GLU", "VAS", "SOL"):
        d = ctrl.ticks[R[g]]
        col = u[:, R[g]]
        assert np.allclose(col[d:k0 + d], col[k0], atol=1e-6), (g, col)   # old input until...
        assert col[k0 + d] > col[k0 + d - 1] + 0.1, (g, col)             # ... d ticks later
    # the first ticks release the tonic pre-stimulation held in the buffer
    assert u[0, R["SOL"]] == pytest.approx(float(P0[SPEC.index("reflex.prestim.SOL")]))
    with pytest.raises(ValueError):
        rx.ReflexController(spec=SPEC + rx.reflex_spec("x", body_weight=BW))
    nodelay = rx.ReflexController(spec=rx.reflex_spec("bal", body_weight=BW), dt=0.005, delays=None)
    assert max(nodelay.ticks) == 0 and nodelay.init(P0).buffer.shape == (1, 18)


def test_gradient_finite(ctrl):
    S = _stack([sensors(trunk_angle=0.05 + 0.01 * t, muscle_force=jnp.full(18, 0.1 + 0.02 * t),
                        muscle_length=jnp.full(18, 0.8 + 0.01 * t)) for t in range(8)])

    def loss(theta):
        p = SPEC.expand(theta)
        def tick(st, s):
            st, u, _ = ctrl.step(p, st, s, 0.0)
            return st, jnp.sum(u ** 2)
        return jnp.sum(jax.lax.scan(tick, ctrl.init(p), S)[1])

    g = np.asarray(jax.jit(jax.grad(loss))(jnp.asarray(SPEC.defaults(free_only=True))))
    assert g.shape == (SPEC.n_free,) and np.all(np.isfinite(g))
    assert np.count_nonzero(g) >= SPEC.n_free // 2                   # most parameters matter here


def test_vmap_equals_single_calls(run_ticks):
    S = _stack([sensors(trunk_angle=0.1 * np.sin(t), grf_heel=jnp.array([0.3, 0.1 * t]))
                for t in range(6)])
    P = jax.random.uniform(jax.random.PRNGKey(1), (64, SPEC.n_all),
                           minval=SPEC.lower(False), maxval=SPEC.upper(False))
    batched = np.asarray(jax.jit(jax.vmap(run_ticks, in_axes=(0, None)))(P, S))
    single = np.stack([np.asarray(run_ticks(P[i], S)) for i in range(0, 64, 9)])
    assert batched.shape == (64, 6, 18)
    np.testing.assert_allclose(batched[::9], single, rtol=1e-5, atol=1e-6)
    assert np.std(batched[:, -1], axis=0).max() > 0.05              # parameters do differ
