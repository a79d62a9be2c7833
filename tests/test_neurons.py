"""Behaviour of the RG half-centre pair (Eq. 2.7, 2.8) and the sigmoid neurons (Eq. 2.9-2.11)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.spinal.neurons import RGParams, RGState, mn, pf, rg_deriv, rg_vdp_deriv, rk4, sn

DT = 0.005
P51 = RGParams(tau_m=0.5, tau_s=10.0, sigma_f=3.0, W_o=0.2)           # single joint (§5.1, see below)
P51_PRINTED = RGParams(tau_m=0.5, tau_s=10.0, sigma_f=30.0, W_o=0.1)  # sigma_f, W_o as printed in §5.1
P232 = RGParams(tau_m=0.35, tau_s=3.5, sigma_f=3.0, W_i=0.124, W_c=0.16, rho_i=0.1,
                rho_c=0.1, mu=1e-6, nu=20.0, lam=1.0, xi=1.0)          # §2.3.2 constants


def eq51(sig):
    """Frequency of Eq. 5.1: sigma_s = 198.5 f^2 + 3.5."""
    return np.sqrt((sig - 3.5) / 198.5)


def freq(x, dt=DT):
    """Mean frequency from upward zero crossings of the second half of x [Hz]."""
    x = np.asarray(x)[len(x) // 2:]
    z = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    assert len(z) >= 3, "no oscillation"
    return (len(z) - 1) / ((z[-1] - z[0]) * dt)


def corr(a, b):
    return float(np.corrcoef(a, b)[0, 1])


@jax.jit
def _run_vdp(sigmas, params=P51):
    """Eq. 2.7 pairs, one per sigma_s, 40 s, single-joint constants, no i_inj. Returns V (T, n, 2)."""
    n = sigmas.shape[0]
    s = RGState(jnp.tile(jnp.array([1.0, -1.0]), (n, 1)), jnp.tile(jnp.array([6.0, -6.0]), (n, 1)),
                jnp.zeros((n, 2)), jnp.ones((n, 2)), jnp.full((n, 2), 0.1))
    f = lambda s, t: rg_vdp_deriv(s, params, sigmas, jnp.zeros(n))
    def body(s, k):
        s = rk4(f, s, k * DT, DT)
        return s, s.V
    return jax.lax.scan(body, s, jnp.arange(8000))[1]


SIGMAS = (21.0, 30.0, 50.0, 75.0, 100.0, 150.0, 200.0)


@pytest.fixture(scope="module")
def vdp_runs():
    return np.asarray(_run_vdp(jnp.array(SIGMAS, jnp.float32)))


def test_eq51_frequency_law(vdp_runs):
    """§5.1: f follows Eq. 5.1 within 5 % for sigma_s in [21, 200] (measured with RK4 5 ms:
    -0.07 % at 21 to +0.23 % at 200).

    Constants: tau_m, tau_s, A_f of §5.1 with sigma_f = 3, W_o = 0.2 (the Eq. 2.7 constants of
    §2.3.2). With the sigma_f = 30, W_o = 0.1 printed in §5.1, Eq. 2.7 runs 6.4 % slow at
    sigma_s = 21 (0.278 vs 0.297 Hz; -4.0 % at 30, -0.27 % at 200; fit 197.3 f^2 + 5.75) and
    does not oscillate below 0.14 Hz although §5.1 states Eq. 5.1 for [0.1; 2] Hz. That residual
    is not integration error (RK4 1 ms and Euler agree to 0.2 %), nor the frequency measure
    (zero crossings of V or y, long FFT agree; V feeds no joint feedback in §5.1). The §2.3.2
    pair matches Eq. 5.1 over 0.1-2 Hz (fit 197.4 f^2 + 3.6), so we read Eq. 5.1 as measured
    with it; the printed pair is kept below as a regression check of that residual."""
    errs = {}
    for k, sig in enumerate(SIGMAS):
        f = freq(vdp_runs[:, k, 0])
        errs[sig] = (f - eq51(sig)) / eq51(sig)
    for sig, e in errs.items():
        assert abs(e) < 0.05, (sig, e)
    # the sigma_f/W_o printed in §5.1: within 5 % only from sigma_s = 30, 5-7 % slow at 21
    printed = np.asarray(_run_vdp(jnp.array([21.0, 30.0], jnp.float32), P51_PRINTED))
    e21, e30 = ((freq(printed[:, k, 0]) - eq51(s)) / eq51(s) for k, s in enumerate((21.0, 30.0)))
    assert -0.07 < e21 < -0.05 and abs(e30) < 0.05, (e21, e30)
    # frequency increases monotonically with sigma_s
    fs = [freq(vdp_runs[:, k, 0]) for k in range(len(SIGMAS))]
    assert np.all(np.diff(fs) > 0)


def test_half_centres_anti_phase(vdp_runs):
    for k in range(len(SIGMAS)):
        V = vdp_runs[4000:, k]
        assert corr(V[:, 0], V[:, 1]) < -0.99
        assert 0.5 < V[:, 0].max() < 3.0        # bounded oscillation


def _run28(sig, T, init_V, init_y, coupling="gated_v", learn=False, amp=0.0, f_inj=1.0,
           params=P232):
    """Two legs of Eq. 2.8 pairs (2, 2), contralateral flexors coupled."""
    s = RGState(jnp.asarray(init_V, jnp.float32), jnp.asarray(init_y, jnp.float32),
                jnp.zeros((2, 2)), jnp.full((2, 2), 1.54), jnp.full((2, 2), 0.821))
    sig = jnp.full(2, sig, jnp.float32)
    def f(s, t):
        i = amp * jnp.sin(2 * jnp.pi * f_inj * t) * jnp.array([1.0, -1.0])
        return rg_deriv(s, params, sig, i, s.y[::-1, 0], s.V[::-1, 0], learn=learn, coupling=coupling)
    def body(s, k):
        s = rk4(f, s, k * DT, DT)
        return s, (s.y, s.dsig)
    return jax.lax.scan(body, s, jnp.arange(int(T / DT)))


_run28 = jax.jit(_run28, static_argnames=("T", "coupling", "learn"))
ANTI = (jnp.zeros((2, 2)), jnp.array([[4.24, -4.24], [-4.24, 4.24]]))     # §2.3.2 init, legs mirrored


@pytest.mark.parametrize("coupling", ["gated_v", "literal"])
def test_gait_constants_frequency(coupling):
    """§2.3.2 constants: the rhythm lies in the human gait range 0.5-1.25 Hz."""
    _, (y, _) = _run28(50.0, 30.0, *ANTI, coupling=coupling)
    y = np.asarray(y)
    f = freq(y[:, 0, 0])
    assert 0.5 <= f <= 1.25, f
    fe, lr = corr(y[3000:, 0, 0], y[3000:, 0, 1]), corr(y[3000:, 0, 0], y[3000:, 1, 0])
    if coupling == "gated_v":
        assert fe < -0.95 and lr < -0.95          # F/E and legs stay anti-phase
    else:
        # printed form: the W_c term slows the flexor only, so F and E drift apart
        assert fe > -0.9


def test_coupled_hip1_flexors_settle_anti_phase():
    """Two legs started near in-phase (and 90 deg apart) end in anti-phase through W_c."""
    for V, y in [(jnp.array([[0.0, 0.0], [0.2, -0.2]]), jnp.array([[4.24, -4.24], [4.0, -4.0]])),
                 (jnp.array([[0.0, 0.0], [1.0, -1.0]]), jnp.array([[4.24, -4.24], [0.0, 0.0]]))]:
        _, (ys, _) = _run28(50.0, 60.0, V, y)
        ys = np.asarray(ys)
        assert corr(ys[:2000, 0, 0], ys[:2000, 1, 0]) > -0.9     # not anti-phase at the start
        assert corr(ys[-2000:, 0, 0], ys[-2000:, 1, 0]) < -0.95
        assert corr(ys[-2000:, 0, 0], ys[-2000:, 0, 1]) < -0.9
    # without W_c the offset persists (the coupling is what does it)
    p0 = P232._replace(W_c=0.0)
    _, (ys, _) = _run28(50.0, 60.0, jnp.array([[0.0, 0.0], [1.0, -1.0]]),
                        jnp.array([[4.24, -4.24], [0.0, 0.0]]), params=p0)
    assert corr(np.asarray(ys)[-2000:, 0, 0], np.asarray(ys)[-2000:, 1, 0]) > -0.9


def test_literal_coupling_is_phase_neutral():
    """The printed Eq. 2.8 coupling does not pull a 90-deg offset to anti-phase (why we
    default to gated_v, see docs/design-notes.md)."""
    _, (ys, _) = _run28(50.0, 60.0, jnp.array([[0.0, 0.0], [1.0, -1.0]]),
                        jnp.array([[4.24, -4.24], [0.0, 0.0]]), coupling="literal")
    assert corr(np.asarray(ys)[-2000:, 0, 0], np.asarray(ys)[-2000:, 1, 0]) > -0.5


@pytest.mark.parametrize("f_inj", [0.7, 1.3])
def test_hebbian_learns_injected_frequency(f_inj):
    """Eq. 2.8 Hebbian rule: sigma_s moves so that the free-running frequency approaches the
    injected sine's (start ~0.97 Hz)."""
    _, (y0, _) = _run28(50.0, 30.0, *ANTI)
    f0 = freq(np.asarray(y0)[:, 0, 0])
    _, (_, dsig) = _run28(50.0, 40.0, *ANTI, learn=True, amp=1.0, f_inj=f_inj)
    learned = 50.0 + float(np.asarray(dsig)[-1, 0, 0])           # flexor's sigma_s
    assert (learned - 50.0) * (f_inj - f0) > 0                   # moved the right way
    _, (y1, _) = _run28(learned, 30.0, *ANTI)
    f1 = freq(np.asarray(y1)[:, 0, 0])
    assert abs(f1 - f_inj) < 0.5 * abs(f0 - f_inj), (f0, f1, f_inj)


def test_eq27_hebbian_direction():
    """Eq. 2.7 (§2.3.2 first constants, eps = 1): sigma_s rises for a faster injected sine."""
    p = RGParams(tau_m=0.5, tau_s=10.0, sigma_f=3.0, W_o=0.2)
    s = RGState(jnp.array([1.0, -1.0]), jnp.array([6.0, -6.0]), jnp.zeros(2), jnp.ones(2), jnp.ones(2))
    def go(f_inj):
        f = lambda s, t: rg_vdp_deriv(s, p, jnp.float32(50.0), 0.5 * jnp.sin(2 * jnp.pi * f_inj * t))
        out = jax.lax.fori_loop(0, 6000, lambda k, s: rk4(f, s, k * DT, DT), s)
        return float(out.dsig[0])
    assert go(1.0) > 0 > go(0.25)          # free-running ~0.49 Hz


def test_sn_pf_mn_shapes_of_response():
    # SN: theta = 6/alpha + theta0: half activation there, ~0 at theta0
    a, t0 = 20.0, 0.1
    assert abs(float(sn(6 / a + t0, a, t0)) - 0.5) < 1e-6
    assert float(sn(t0, a, t0)) < 0.01 and float(sn(1.0, a, t0)) > 0.99
    # PF: theta_MLR = 5 clamps, averaging divides by n + 1
    S, W = jnp.array([[1.0]]), jnp.array([2.0])
    on = pf(jnp.array([3.0]), 1.0, S, W, 1, 10.0, 0.5, 1.0, 0.0)      # I = 2.5
    off = pf(jnp.array([3.0]), 1.0, S, W, 1, 10.0, 0.5, 1.0, 5.0)
    assert float(on[0]) > 0.99 and float(off[0]) < 1e-6
    half = pf(jnp.array([1.0]), 1.0, S, W, 1, 10.0, 1.5, 1.0, 0.0)    # I = 1.5 = theta
    assert abs(float(half[0]) - 0.5) < 1e-6
    # MN in [0, 1], inhibitory input lowers it
    m1 = mn(jnp.array([1.0]), 4.0, jnp.array([[0.0]]), jnp.array([-3.0]), 1, 5.0, 1.0)
    m2 = mn(jnp.array([1.0]), 4.0, jnp.array([[1.0]]), jnp.array([-3.0]), 1, 5.0, 1.0)
    assert 0.0 <= float(m2[0]) < float(m1[0]) <= 1.0


def test_no_nan_at_extremes():
    """Guards: sigma_s below sigma_f - 1 (negative sqrt argument), tiny A_f, huge inputs."""
    p = P232._replace(sigma_f=6.0, tau_m=0.2, tau_s=1.0)
    s = RGState(jnp.zeros((1, 2)), jnp.array([[1e-7, -1e-7]]), jnp.zeros((1, 2)),
                jnp.full((1, 2), 1e-4), jnp.full((1, 2), 5.0))   # eps rule diverges unguarded
    f = lambda s, t: rg_deriv(s, p, jnp.array([5.0]), jnp.array([3.0]), jnp.zeros(1), learn=True)
    out = jax.lax.fori_loop(0, 400, lambda k, s: rk4(f, s, k * DT, DT), s)
    assert all(np.isfinite(np.asarray(x)).all() for x in out)
    g = jax.grad(lambda a: sn(jnp.float32(1e4), a, 0.0) + pf(jnp.array([1e4]), 1.0, jnp.zeros((1, 0)),
                 jnp.zeros(0), 0, a, 0.0, 1.0, 0.0)[0])(jnp.float32(1e-6))
    assert np.isfinite(float(g))
