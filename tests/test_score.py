"""Cross-correlation criterion (thesis §4.4): recovery, discrimination, numpy equivalence."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.analysis.reference import load_default_reference, periodic_interp
from mjxgait.analysis.score import pattern_bank, xcorr, xcorr_full, xcorr_smooth

DT = 0.01
N = 700
SKIP = 1.0
PERIODS = np.round(np.arange(0.8, 1.61, 0.05), 4)   # 17 periods, step 0.05 s
NSH = 40
NAMES = ["hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l", "emg.soleus_r", "emg.tib_ant_r"]


def synth(ref, period, t0, n=N, dt=DT, t_start=0.0):
    t = t_start + np.arange(n) * dt
    return periodic_interp(ref.mean, (t - t0) / period)           # (S, n)


def circ_err(a, b, p):
    d = abs(a - b) % p
    return min(d, p - d)


@pytest.fixture(scope="module")
def ref():
    return load_default_reference(NAMES)


@pytest.fixture(scope="module")
def batch(ref):
    rng = np.random.default_rng(1)
    clean = synth(ref, 1.10, 0.33)
    sigs = [clean,                                                # 0 on-grid period
            synth(ref, 1.123, 0.71),                              # 1 off-grid period
            rng.normal(size=clean.shape),                         # 2 noise
            clean[:, ::-1].copy(),                                # 3 time reversed
            phase_scramble(clean, rng),                           # 4 phase scrambled
            clean + 0.05 * rng.normal(size=clean.shape)]          # 5 small noise
    return np.stack(sigs).astype(np.float32)


def phase_scramble(x, rng):
    f = np.fft.rfft(x, axis=-1)
    ph = np.exp(1j * rng.uniform(0, 2 * np.pi, size=f.shape[-1]))
    ph[0] = 1.0
    return np.fft.irfft(f * ph, n=x.shape[-1], axis=-1)          # same spectrum per signal


@pytest.fixture(scope="module")
def result(ref, batch):
    return xcorr_full(batch, ref, DT, PERIODS, NSH, skip_s=SKIP)


def test_shapes_and_range(result, batch):
    B = batch.shape[0]
    sim, per, ph, mat = xcorr(batch, load_default_reference(NAMES), DT, PERIODS, NSH, skip_s=SKIP)
    assert sim.shape == per.shape == ph.shape == (B,)
    assert mat.shape == (B, len(PERIODS), NSH)
    assert np.all((np.asarray(mat) >= 0) & (np.asarray(mat) <= 1))
    np.testing.assert_allclose(sim, result.similarity, rtol=1e-6)


def test_recovers_period_and_phase(result):
    sim, per, ph = map(np.asarray, result[:3])
    assert sim[0] > 0.99 and sim[1] > 0.95   # off-grid period: phase drifts over the window
    assert abs(per[0] - 1.10) < 1e-4                              # exact grid point
    assert circ_err(ph[0], 0.33, per[0]) <= per[0] / NSH + 1e-6    # within one shift step
    assert abs(per[1] - 1.123) <= 0.05 + 1e-6                      # within one grid step
    # off grid, the best pattern aligns the cycles mid-window: compare IC times there
    tc = 0.5 * (SKIP + N * DT)
    ic_fit = ph[1] + per[1] * np.round((tc - ph[1]) / per[1])
    ic_true = 0.71 + 1.123 * np.round((ic_fit - 0.71) / 1.123)
    assert abs(ic_fit - ic_true) <= 2 * per[1] / NSH


def test_discriminates(result):
    sim = np.asarray(result.similarity)
    assert sim[2] < 0.65, sim                 # white noise ~ 0.5 + max-over-grid bias
    assert sim[3] < sim[0] - 0.1              # time reversed
    assert sim[4] < sim[0] - 0.1              # phase scrambled, same spectrum
    assert sim[5] > 0.95                      # small additive noise still matches
    assert sim[0] > sim[3] and sim[0] > sim[4] and sim[0] > sim[2]


def numpy_loop(sig, refm, dt, periods, n_shifts, skip_s, alive=None, weights=None):
    """Straightforward per-candidate / period / shift / signal loop (float64)."""
    B, S, n = sig.shape
    k0 = int(round(skip_s / dt))
    t = np.arange(k0, n) * dt
    w = np.ones(S) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    out = np.zeros((B, len(periods), n_shifts))
    for b in range(B):
        m = np.ones(n - k0, bool) if alive is None else alive[b, k0:]
        for i, P in enumerate(periods):
            for j in range(n_shifts):
                pat = periodic_interp(refm, (t - j * P / n_shifts) / P)
                acc = 0.0
                for s in range(S):
                    x, p = sig[b, s, k0:][m], pat[s][m]
                    x, p = x - x.mean(), p - p.mean()
                    r = x @ p / (np.linalg.norm(x) * np.linalg.norm(p) + 1e-12)
                    acc += w[s] * (r + 1) / 2
                out[b, i, j] = acc * m.mean()
    return out


def test_matches_numpy_loop(ref, batch):
    sig, periods, nsh = batch[:3, :3, :300], PERIODS[::4], 7
    refm = ref.mean[:3]
    w = np.array([1.0, 2.0, 0.5])
    alive = np.ones((3, 300), bool)
    alive[1, 200:] = False
    for al in (None, alive):
        got = xcorr_full(sig, refm, DT, periods, nsh, skip_s=0.5, alive=al, weights=w, chunk_size=2)
        exp = numpy_loop(sig.astype(np.float64), refm, DT, periods, nsh, 0.5, al, w)
        np.testing.assert_allclose(np.asarray(got.matrix), exp, atol=2e-4)
        np.testing.assert_allclose(np.asarray(got.similarity), exp.reshape(3, -1).max(-1), atol=2e-4)


def test_chunking_equivalent(ref, batch, result):
    r2 = xcorr_full(batch, ref, DT, PERIODS, NSH, skip_s=SKIP, chunk_size=4)   # 6 -> 2 chunks, padded
    np.testing.assert_allclose(np.asarray(r2.matrix), np.asarray(result.matrix), atol=1e-6)
    np.testing.assert_allclose(np.asarray(r2.per_signal), np.asarray(result.per_signal), atol=1e-6)


def test_per_signal_and_bank(ref, result):
    ps = np.asarray(result.per_signal)
    assert ps.shape == (6, len(NAMES))
    assert np.all(ps[0] > 0.99)
    bank = pattern_bank(ref, DT, PERIODS, NSH, N, SKIP)
    assert bank.shape == (len(NAMES), len(PERIODS) * NSH, N - 100)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(bank), axis=-1), 1.0, atol=1e-4)


def test_alive_mask(ref, batch):
    sig = batch[:1]
    alive = np.ones((3, N), bool)
    alive[1, 400:] = False          # falls at 4 s: 300 of 600 window samples alive
    alive[2, :] = False
    r = xcorr_full(np.repeat(sig, 3, 0), ref, DT, PERIODS, NSH, skip_s=SKIP, alive=alive)
    sim = np.asarray(r.similarity)
    assert sim[0] > 0.99
    assert abs(sim[1] - 0.5 * sim[0]) < 0.02
    assert sim[2] == 0.0
    # garbage after the fall does not matter when not penalised
    sig2 = np.repeat(sig, 2, 0).copy()
    sig2[1, :, 400:] = 1e3 * np.random.default_rng(0).normal(size=(sig2.shape[1], N - 400))
    r2 = xcorr_full(sig2, ref, DT, PERIODS, NSH, skip_s=SKIP, alive=alive[:2], penalize_fall=False)
    assert np.asarray(r2.similarity)[1] > 0.99


def test_smooth_gradient_finite(ref, batch, result):
    x = jnp.asarray(np.concatenate([batch[:2], np.zeros_like(batch[:1])]))  # incl. constant
    f = lambda s: jnp.sum(xcorr_smooth(s, ref, DT, PERIODS, NSH, 0.005, skip_s=SKIP)[0])  # noqa: E731
    g = jax.grad(f)(x)
    assert np.all(np.isfinite(np.asarray(g)))
    assert float(jnp.max(jnp.abs(g))) > 0
    sm, sp, sph, _ = xcorr_smooth(x, ref, DT, PERIODS, NSH, 1e-3, skip_s=SKIP)
    hard = np.asarray(result.similarity)[:2]
    assert np.all(np.asarray(sm)[:2] <= hard + 1e-6) and np.all(np.asarray(sm)[:2] > hard - 0.01)
    assert abs(float(sp[0]) - 1.10) < 0.05
    assert abs(float(np.asarray(sm)[2]) - 0.5) < 1e-3         # constant signal -> r = 0 -> 0.5


def test_bad_shapes(ref, batch):
    with pytest.raises(ValueError, match="n_signals"):
        xcorr(batch[:, :3], ref, DT, PERIODS, NSH)
    with pytest.raises(ValueError, match="window"):
        xcorr(batch, ref, DT, PERIODS, NSH, skip_s=100.0)


def test_periodic_interp_one_implementation_numpy_and_jax():
    """reference.periodic_interp serves NumPy (float64) and JAX (float32, jit) alike and
    equals np.interp on the wrapped cycle, also for a non-uniform sample grid."""
    r = np.random.default_rng(0)
    x = r.normal(size=(3, 17))
    ph = r.uniform(-2.0, 3.0, 50)
    want = np.stack([np.interp(np.mod(ph, 1.0), np.arange(18) / 17, np.r_[row, row[0]]) for row in x])
    np.testing.assert_allclose(periodic_interp(x, ph), want, atol=1e-12)
    got = jax.jit(periodic_interp)(jnp.asarray(x, jnp.float32), jnp.asarray(ph, jnp.float32))
    assert got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), want, atol=2e-5)
    po = np.sort(r.uniform(0.0, 1.0, 17))
    want2 = np.stack([np.interp(np.mod(ph, 1.0), np.r_[po, po[0] + 1], np.r_[row, row[0]]) for row in x])
    np.testing.assert_allclose(periodic_interp(x, ph, po), want2, atol=1e-12)
