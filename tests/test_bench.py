"""Accuracy-guard statistics of mjxgait.bench (the GPU numbers themselves are never asserted)."""
import math

import numpy as np

from mjxgait.benchmarks import guard as bench_guard


def test_rank_corr():
    a = np.array([0.1, 0.5, 0.3, 0.9])
    assert bench_guard._rank_corr(a, a) == 1.0
    assert bench_guard._rank_corr(a, -a) == -1.0
    assert bench_guard._rank_corr(a, 10 * a + 3) == 1.0                 # monotone transform: same ranks
    assert abs(bench_guard._rank_corr(a, np.array([0.5, 0.1, 0.9, 0.3]))) < 1.0
    assert math.isnan(bench_guard._rank_corr(a, np.ones(4)))


def test_guard_pass_criterion():
    ok = {"fell_agreement": 1.0, "distance_rank_corr": 0.95, "xcorr_rank_corr": 0.92,
          "distance_abs_diff_median": 0.04}
    assert bench_guard.guard_passes(ok)
    # the H100 baseline of docs/performance.md: xcorr ranks 0.85 < 0.9 -> fails
    assert not bench_guard.guard_passes(dict(ok, xcorr_rank_corr=0.850))
    assert not bench_guard.guard_passes(dict(ok, fell_agreement=0.85))
    assert not bench_guard.guard_passes(dict(ok, distance_abs_diff_median=0.29))
    assert not bench_guard.guard_passes(dict(ok, distance_rank_corr=float("nan")))
