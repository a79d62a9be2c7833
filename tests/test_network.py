"""The CPG network architectures (built by the registry): parameter specs, jit/vmap/grad,
anti-phase legs, MLR clamping, phase4's reflex merge. Pure JAX with hand-built Sensors (no
MJX model)."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.spinal import mlr, registry
from mjxgait.analysis import rhythm
from mjxgait.body.model import body_facts
from mjxgait.spinal.cpg_networks import b2_weight
from mjxgait.core.errors import ConfigError
from mjxgait.core.params import ParamError
from mjxgait.core.types import MUSCLE_NAMES, Sensors

DT = 0.005
NETWORKS = ("single_joint", "joint6", "muscle8", "phase4")
WALKING = ("joint6", "muscle8", "phase4")
BODY = body_facts("gait2d")


def make_controller(arch, options=None, **kw):
    return registry.make(arch, options, body=BODY, **kw)


def fake_sensors(t):
    """A crude walking-like body: legs in anti-phase, 1 Hz."""
    ph = 2 * jnp.pi * t
    leg = jnp.stack([jnp.sin(ph), -jnp.sin(ph)])                          # (2,)
    mus = jnp.concatenate([jnp.full(9, leg[0]), jnp.full(9, leg[1])])
    return Sensors(muscle_length=1.0 + 0.2 * mus, muscle_velocity=1.5 * jnp.cos(ph) * jnp.sign(mus + 1e-3),
                   muscle_force=0.3 * (1 + mus), grf_heel=jnp.maximum(leg, 0.0), grf_toe=jnp.maximum(-leg, 0.0) * 0.8,
                   trunk_angle=0.05 * jnp.sin(ph), trunk_angvel=0.1 * jnp.cos(ph),
                   joint_angle=jnp.concatenate([0.4 * leg[:1], -0.5 + 0 * leg[:1], 0.1 * leg[:1],
                                                0.4 * leg[1:], -0.5 + 0 * leg[1:], 0.1 * leg[1:]]),
                   joint_vel=jnp.zeros(6), pelvis_pos=jnp.array([t, 0.95]), pelvis_vel=jnp.array([1.0, 0.0]))


def still_sensors(t):
    z2 = jnp.zeros(2)
    return Sensors(jnp.ones(18), jnp.zeros(18), jnp.zeros(18), z2, z2, jnp.float32(0), jnp.float32(0),
                   jnp.zeros(6), jnp.zeros(6), z2, z2)


@functools.lru_cache(maxsize=None)
def _rollout_fn(ctrl, n, sens):
    def run(p):
        def body(st, k):
            t = k * DT
            st, u, aux = ctrl.step(p, st, sens(t), t)
            return st, (u, aux)
        return jax.lax.scan(body, ctrl.init(p), jnp.arange(n))[1]
    return jax.jit(run)


def rollout(ctrl, p, n, sens=fake_sensors):
    return _rollout_fn(ctrl, n, sens)(jnp.asarray(p, jnp.float32))


@pytest.fixture(scope="module")
def ctrls():
    return {a: make_controller(a, dt=DT) for a in NETWORKS}


def test_param_counts(ctrls):
    counts = {a: c.spec.n_free for a, c in ctrls.items()}
    for a in WALKING:
        assert 44 <= counts[a] <= 130, counts
    net_only = make_controller("phase4", {"reflex": False}).spec.n_free
    assert 44 <= net_only < counts["phase4"]
    for c in ctrls.values():                       # hierarchical names
        assert all("." in n for n in c.spec.names)
        assert "muscle.iliopsoas.w" in c.spec.names


@pytest.mark.parametrize("arch", NETWORKS)
def test_every_arch_runs_jitted_in_unit_interval(ctrls, arch):
    c = ctrls[arch]
    u, aux = rollout(c, c.spec.defaults(), 400)
    u = np.asarray(u)
    assert u.shape == (400, len(MUSCLE_NAMES)) and np.isfinite(u).all()
    assert u.std(0).max() > 0.05                 # something is rhythmic
    if arch == "single_joint":
        assert np.all(u[:, 9:] == 0)             # left leg not driven
    for v in aux.values():
        assert np.isfinite(np.asarray(v)).all()


def test_legs_start_and_stay_anti_phase(ctrls):
    for a in WALKING:
        c = ctrls[a]
        _, aux = rollout(c, c.spec.defaults(), 3000, still_sensors)
        rg = np.asarray(aux["rg"])                # (T, 2, n, 2)
        for k in range(rg.shape[2]):
            r, l = rg[:, 0, k, 0], rg[:, 1, k, 0]
            np.testing.assert_allclose(r[0], -l[0], rtol=1e-5, atol=1e-5)
            assert np.corrcoef(r[1500:], l[1500:])[0, 1] < -0.95, (a, k)


def test_freezing_of_gait_clamps_without_phase_reset():
    """§5.3.3: theta_MLR = 5 from 3 to 7 s silences the MNs while the RG keeps oscillating;
    after release the output is that of the unperturbed run (same phase)."""
    fog = make_controller("muscle8", dt=DT, mlr=mlr.freezing_of_gait())
    ref = make_controller("muscle8", dt=DT)
    p = fog.spec.defaults()
    u1, a1 = rollout(fog, p, 2400, still_sensors)
    u0, a0 = rollout(ref, p, 2400, still_sensors)
    t = np.arange(2400) * DT
    u1, u0 = np.asarray(u1), np.asarray(u0)
    clamp = (t >= 3.2) & (t < 7.0)
    assert u1[clamp].max() < 1e-3 and u0[clamp].max() > 0.5
    rg1 = np.asarray(a1["rg"])
    assert np.ptp(rg1[clamp][:, 0, 0, 0]) > 1.0                  # RG still oscillating
    np.testing.assert_allclose(rg1, np.asarray(a0["rg"]), atol=1e-5)
    after = t >= 7.3
    np.testing.assert_allclose(u1[after], u0[after], atol=1e-4)   # no phase reset


def test_phase4_clamp_and_reflex_combination():
    """§5.4/§5.5: u = max(u_CPG, sens_sens * u_reflex); the clamped CPG gives ~0."""
    c = make_controller("phase4", dt=DT, mlr=mlr.MLRConfig(theta_mlr=mlr.Schedule.constant(5.0),
                                                           sens_sens=mlr.Schedule((0.0, 1.0), (0.0, 1.0))))
    u, aux = rollout(c, c.spec.defaults(), 400)
    u, ucpg = np.asarray(u), np.asarray(aux["u_cpg"])
    assert ucpg.max() < 1e-2
    np.testing.assert_allclose(u[:190], ucpg[:190], atol=1e-7)    # sens_sens = 0: CPG only
    assert np.all(u >= ucpg - 1e-7) and u[210:].max() > 0.05       # reflexes on from 1 s
    with pytest.raises(ConfigError, match="no reflex"):
        make_controller("single_joint", {"reflex": True})
    with pytest.raises(ConfigError, match="body facts"):
        registry.make("phase4")                     # the reflexes need the model's body weight


def test_single_joint_sigma_override_sets_frequency():
    """Constant sigma_s override (config mlr.sigma_s) replaces the parameter: 21 vs 75."""
    fs = {}
    for sig in (21.0, 75.0):
        c = make_controller("single_joint", dt=DT, sigma_s=sig)
        _, aux = rollout(c, c.spec.defaults(), 8000, still_sensors)
        V = np.asarray(aux["rg"])[4000:, 0, 0, 0]
        z = np.where((V[:-1] < 0) & (V[1:] >= 0))[0]
        fs[sig] = (len(z) - 1) / ((z[-1] - z[0]) * DT)
    assert abs(fs[75.0] - 0.600) < 0.03 and abs(fs[21.0] - 0.297) < 0.025, fs
    # §5.1.2 schedule (75 -> 21, here at 20 s of 40 s): the per-segment frequency that
    # simulate reports (rhythm.segment_frequencies on the F - E output) follows Eq. 5.1 to 3 %
    sched = make_controller("single_joint", dt=DT, mlr=mlr.sigma_step_single_joint(t_change=20.0))
    _, aux = rollout(sched, sched.spec.defaults(), 8000, still_sensors)
    s = np.asarray(aux["sigma_s"])
    assert s[0] == 75.0 and s[-1] == 21.0
    t = DT * np.arange(1, 8001)
    segs = rhythm.constant_segments(t, s)
    assert [(a, b, v) for a, b, v in segs] == [(0.0, 20.0, 75.0), (20.0, 40.0, 21.0)]
    rg = np.asarray(aux["rg"])[:, 0, 0]
    for method in ("crossings", "fft"):
        f = rhythm.segment_frequencies(t, rg[:, 0] - rg[:, 1], segs, settle_s=3.0, method=method)
        for fk, (_, _, sig) in zip(f, segs):
            assert abs(fk / rhythm.eq51_frequency(sig) - 1) < 0.03, (method, sig, fk)


def test_spec_round_trip_and_rejects_bad_files(ctrls, tmp_path):
    spec = ctrls["muscle8"].spec
    rng = np.random.default_rng(0)
    theta = rng.uniform(spec.lower(), spec.upper()).astype(np.float32)
    d = spec.to_dict(theta)
    assert set(d) == set(spec.names)
    np.testing.assert_allclose(spec.from_dict(d), theta, rtol=1e-6)
    path = spec.save(tmp_path / "p.json", theta, arch="muscle8")
    np.testing.assert_allclose(spec.load(path), theta, rtol=1e-6)
    (tmp_path / "bad.json").write_text('{"params": {"hip1.pf.nope": 1.0}}')
    with pytest.raises(ParamError, match="unknown"):
        spec.load(tmp_path / "bad.json")
    (tmp_path / "nan.json").write_text('{"params": {"hip1.pf.alpha": NaN}}')
    with pytest.raises(ParamError, match="finite"):
        spec.load(tmp_path / "nan.json")
    with pytest.raises(ParamError, match="bounds"):
        spec.from_dict({"hip1.pf.alpha": 1e6})


def test_phase4_muscle_weights_from_table_b2(ctrls):
    spec = ctrls["phase4"].spec
    w = dict(zip(spec.names, spec.defaults()))
    assert abs(w["muscle.iliopsoas.w"] - (0.85 + 0.58) / 2) < 1e-6
    assert abs(w["muscle.tib_ant.w"] - 0.79) < 1e-6 and abs(b2_weight("soleus") - 0.46) < 1e-9


def test_grad_of_one_step_is_finite(ctrls):
    c = ctrls["muscle8"]
    theta0 = jnp.asarray(c.spec.defaults(free_only=True))
    def loss(theta):
        p = c.spec.expand(theta)
        st, u, _ = c.step(p, c.init(p), fake_sensors(jnp.float32(0.2)), jnp.float32(0.2))
        return jnp.sum(u ** 2)
    g = np.asarray(jax.jit(jax.grad(loss))(theta0))
    assert np.isfinite(g).all() and np.abs(g).max() > 0


@pytest.mark.slow
@pytest.mark.parametrize("arch", ["muscle8", pytest.param("phase4", marks=pytest.mark.full_check)])
def test_grad_wrt_free_vector_is_finite(ctrls, arch):
    c = ctrls[arch]
    theta0 = jnp.asarray(c.spec.defaults(free_only=True))
    def loss(theta):
        p = c.spec.expand(theta)
        st = c.init(p)
        def body(st, k):
            st, u, _ = c.step(p, st, fake_sensors(k * DT), k * DT)
            return st, u
        return jnp.sum(jax.lax.scan(body, st, jnp.arange(40))[1] ** 2)
    g = np.asarray(jax.jit(jax.grad(loss))(theta0))
    assert np.isfinite(g).all() and np.abs(g).max() > 0


def test_vmap_matches_single_calls_and_no_nan_in_bounds(ctrls):
    c = ctrls["muscle8"]
    rng = np.random.default_rng(1)
    lo, hi = c.spec.lower(free_only=False), c.spec.upper(free_only=False)
    P = rng.uniform(lo, hi, size=(64, c.spec.n_all)).astype(np.float32)
    P = np.concatenate([P, lo[None], hi[None]])                         # + the two corners
    sens = fake_sensors(jnp.float32(0.3))
    def one(p):
        st, u, _ = c.step(p, c.init(p), sens, jnp.float32(0.3))
        return u, st["rg"].y
    ub, yb = jax.jit(jax.vmap(one))(jnp.asarray(P))
    f1 = jax.jit(one)
    for i in range(64):
        u1, y1 = f1(jnp.asarray(P[i]))
        np.testing.assert_allclose(ub[i], u1, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(yb[i], y1, rtol=1e-5, atol=1e-5)
    # 2 s of rollout for every candidate stays finite
    U, _ = jax.vmap(_rollout_fn(c, 400, fake_sensors))(jnp.asarray(P))
    U = np.asarray(U)
    assert np.isfinite(U).all()
