"""Does gradient refinement help after CMA-ES? Start from a sweep's best parameters,
ascend the smooth score through the differentiable rollout (shorter horizon), and compare
the exact (full-horizon) fitness before/after, and against spending the same wall time on
random perturbations of the same size. Prints JSON.

    python scripts/research/refine_study.py RUN_DIR [--steps 20] [--horizon 1.0] [--lr 0.02]
"""
import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait import build_experiment, load_config
from mjxgait.search import refine


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--horizon", type=float, default=1.0)
    ap.add_argument("--lr", type=float, default=0.02)
    ap.add_argument("--perturb", type=int, default=0)
    ap.add_argument("--random-baseline", action="store_true",
                    help="also score a random-sign walk with Adam's step size (lr per coordinate in z), "
                         "as many iterates as the refinement scored exactly: does the gradient beat chance?")
    a = ap.parse_args()
    cfg = load_config(a.run / "config.toml")
    ex = build_experiment(cfg)
    short = cfg.with_(duration_s=a.horizon)
    ex_s = build_experiment(short)
    theta0 = ex.spec.load(a.run / "best_params.json")

    def smooth(th):
        fit, _ = ex_s.score(ex_s.rollout(th[None]), smooth_temperature=0.02)
        return jnp.nan_to_num(fit[0], nan=-1e3)

    exact = jax.jit(ex.fitness)
    t0 = time.perf_counter()
    rr = refine(smooth, theta0, ex.spec, steps=a.steps, lr=a.lr, clip_norm=1.0, exact_fn=exact,
                n_perturb=a.perturb, perturb_scale=0.05 if a.perturb else 0.0)
    wall = time.perf_counter() - t0
    print(json.dumps({"run": str(a.run), "steps": a.steps, "horizon_s": a.horizon, "lr": a.lr,
                      "exact_before": rr.value0, "exact_after": rr.value, "improved": bool(rr.improved),
                      "best_step": int(rr.best_step), "smooth_values": np.round(rr.values, 4).tolist(),
                      "grad_norms": np.round(rr.grad_norms, 4).tolist(), "skipped": int(np.sum(rr.skipped)),
                      "eval_steps": np.asarray(rr.eval_steps).tolist(),
                      "eval_values": np.round(rr.eval_values, 4).tolist(), "wall_s": wall,
                      **(_random_baseline(ex, exact, theta0, rr, a.lr) if a.random_baseline else {})}, indent=1))


def _random_baseline(ex, exact, theta0, rr, lr):
    from mjxgait.search.bounds import to_bounded, to_unbounded
    lo, hi = jnp.asarray(ex.spec.lower()), jnp.asarray(ex.spec.upper())
    z = to_unbounded(jnp.asarray(theta0, jnp.float32), lo, hi)
    rng = np.random.default_rng(0)
    n = len(rr.eval_steps)
    walk = np.cumsum(lr * rng.choice([-1.0, 1.0], size=(n, z.shape[0])), axis=0)
    cands = np.concatenate([np.asarray(theta0)[None],
                            np.asarray(to_bounded(z[None] + jnp.asarray(walk, jnp.float32), lo, hi))])
    vals = np.asarray(exact(jnp.asarray(cands, jnp.float32)), np.float64)   # same batch shape: no recompile
    return {"random_walk_values": np.round(vals[1:], 4).tolist(), "random_walk_best": float(np.nanmax(vals[1:])),
            "random_walk_exact_before": float(vals[0])}


if __name__ == "__main__":
    main()
