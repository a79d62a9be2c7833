"""Per-segment rhythm analysis of simulate's report (§5.1.2, §5.2.2): synthetic signals
with known frequencies, no simulation."""
import numpy as np
import pytest

from mjxgait.analysis import rhythm

DT = 0.01


def chirp_steps(freqs, seg_s, harmonic=0.4, noise=0.0, seed=0):
    """Phase-continuous signal holding each frequency for seg_s; sample i at (i + 1) DT."""
    n = int(round(seg_s / DT))
    f = np.repeat(freqs, n)
    t = DT * np.arange(1, len(f) + 1)
    ph = 2 * np.pi * np.cumsum(f) * DT
    x = np.sin(ph) + harmonic * np.sin(2 * ph + 0.7)      # skewed, double-bumped cycle
    x += noise * np.random.default_rng(seed).standard_normal(len(x))
    return t, x, np.repeat(np.arange(len(freqs), dtype=float) * 10 + 20, n)


@pytest.mark.parametrize("method", ["crossings", "fft"])
def test_segment_frequencies_recover_known_steps(method):
    freqs = [0.6, 0.3, 1.1]
    t, x, sig = chirp_steps(freqs, 20.0, noise=0.05)
    segs = rhythm.constant_segments(t, sig)
    assert [s[:2] for s in segs] == [(0.0, 20.0), (20.0, 40.0), (40.0, 60.0)]
    assert [s[2] for s in segs] == [20.0, 30.0, 40.0]
    f = rhythm.segment_frequencies(t, x, segs, settle_s=3.0, method=method)
    np.testing.assert_allclose(f, freqs, rtol=0.01)


def test_crossings_hysteresis_ignores_chatter_and_flat_segments():
    t, x, _ = chirp_steps([0.5], 20.0, harmonic=0.0)
    x = x + 0.02 * np.sign(np.sin(2 * np.pi * 40 * t))    # 40-Hz chatter around every crossing
    assert rhythm.crossing_frequency(x, DT) == pytest.approx(0.5, rel=0.01)
    assert np.isnan(rhythm.crossing_frequency(np.zeros(500), DT))
    assert rhythm.constant_segments(t, np.full(len(t), 75.0)) == []          # no schedule
    assert rhythm.constant_segments(t, np.linspace(0, 1, len(t))) == []      # linear ramp
    assert rhythm.eq51_frequency(75.0) == pytest.approx(0.6, abs=0.001)     # Eq. 5.1
    assert rhythm.eq51_frequency(21.0) == pytest.approx(0.2969, abs=1e-4)
