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


def test_bench_against_times_both_and_reports_the_ratio():
    """``bench --against``: a stub experiment whose second variant does 3x the work (a longer
    loop over the same simulated duration) comes out slower, with the ratio of sim-s/s."""
    from types import SimpleNamespace

    import jax
    import jax.numpy as jnp

    from mjxgait.benchmarks.kernels import bench_against

    def stub(work):
        def rollout(t):
            x = jax.lax.fori_loop(0, work, lambda i, x: jnp.sin(x) @ jnp.ones((t.shape[1], t.shape[1])), t)
            return SimpleNamespace(traj=(x,), aux=(), qpos=x, metrics=SimpleNamespace(distance_m=x[:, 0]))
        spec = SimpleNamespace(lower=lambda: np.zeros(64, np.float32), upper=lambda: np.ones(64, np.float32))
        return SimpleNamespace(rollout=rollout, spec=spec, sim_cfg=SimpleNamespace(duration_s=1.0),
                               initial_theta=lambda: np.full(64, 0.5, np.float32))

    r = bench_against(stub(2000), stub(6000), batch=64, reps=3)
    assert r["a"]["sim_s_per_s"] == 64 / r["a"]["wall_s"] and len(r["b"]["walls_s"]) == 3
    assert r["ratio_b_over_a"] < 0.8
