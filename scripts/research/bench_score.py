"""Scoring cost vs rollout cost (issue: score must be a small fraction of the rollout).

Scores B recorded 10-s trajectories (100 Hz) of 12 signals (6 joint angles + 6 EMG
envelopes) against the shipped reference on the default grid (25 periods x 40 shifts),
after jit, and measures the rollout throughput of the muscle8 controller at a small batch
in the same process. Prints JSON.

    python scripts/research/bench_score.py [--batch 4096] [--rollout-batch 32]
"""
import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait import load_config, build_experiment, load_default_reference
from mjxgait.analysis import score


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--rollout-batch", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args()
    ref = load_default_reference()
    names = list(ref.signal_names[:6]) + [n for n in ref.signal_names if n.startswith("emg.")][:6]
    r = ref.select(names)
    dt, T = 0.01, int(round(a.seconds / 0.01))
    rng = np.random.default_rng(0)
    t = dt * np.arange(1, T + 1)
    base = np.stack([np.interp(np.mod(t / 1.1, 1.0), np.arange(r.n_ref) / r.n_ref, m, period=1.0) for m in r.mean])
    sig = jnp.asarray(base[None] + 0.1 * rng.standard_normal((a.batch, len(names), T)), jnp.float32)
    alive = jnp.ones((a.batch, T), bool)
    periods = jnp.linspace(0.8, 2.0, 25)
    f = lambda s: score.xcorr_full(s, r, dt, periods, 40, skip_s=2.0, alive=alive, t_start=dt).similarity  # noqa: E731
    jax.block_until_ready(f(sig))
    ts = []
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(f(sig + 1e-6))
        ts.append(time.perf_counter() - t0)
    score_s = float(np.median(ts))
    ex = build_experiment(load_config("muscle8_walk", ["duration_s=1.0"]))
    th = jnp.tile(jnp.asarray(ex.spec.defaults(free_only=True)), (a.rollout_batch, 1))
    g = jax.jit(lambda x: ex.rollout(x).metrics.distance_m)
    jax.block_until_ready(g(th))
    t0 = time.perf_counter()
    jax.block_until_ready(g(th + 1e-6))
    roll = time.perf_counter() - t0
    sim_s_per_s = a.rollout_batch * 1.0 / roll
    rollout_est = a.batch * a.seconds / sim_s_per_s
    print(json.dumps({"device": str(jax.devices()[0]), "batch": a.batch, "signals": len(names), "samples": T,
                      "grid": [25, 40], "score_s": score_s, "rollout_sim_s_per_s": sim_s_per_s,
                      "rollout_batch": a.rollout_batch,
                      "rollout_s_for_batch_estimated_from_throughput": rollout_est,
                      "score_fraction_of_rollout": score_s / rollout_est}, indent=1))


if __name__ == "__main__":
    main()
