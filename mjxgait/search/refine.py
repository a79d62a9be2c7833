"""Gradient refinement (optax) of a CMA-ES result through the differentiable rollout.

Works in the smooth sigmoid space of :func:`mjxgait.search.bounds.to_bounded` so the bounds
hold; see :func:`refine`. :data:`REFINE_DEFAULT` is the one place where the refinement default
lives (chosen from the gradient study, docs/gradients.md); the scenario resolves a config's
``optimizer.refine_*`` keys against it into plain :class:`RefineSettings`
(:func:`mjxgait.scenario.runs.refine_settings`). :func:`random_sign_baseline` is the matched
chance baseline the sweep reports next to the refinement's gain.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjxgait.search.bounds import to_bounded, to_unbounded
from mjxgait.core.params import ParamSpec


# -- gradient refinement ------------------------------------------------------------------------
class RefineResult(NamedTuple):
    """``theta``: chosen point (bounded), the best by ``exact_fn`` among theta0 and the
    evaluated iterates (theta0 itself when nothing improved); ``value``/``value0``: its / theta0's
    exact value; ``improved``: ``value`` strictly better than ``value0``; ``best_step``: the
    iterate chosen (-1 = theta0). Per step (``steps,``): ``values`` (smoothed score before the
    update), ``grad_norms`` (before clipping, in z), ``skipped`` (non-finite gradient).
    ``eval_steps``/``eval_values``: iterates scored exactly and their scores."""

    theta: np.ndarray
    value: float
    value0: float
    improved: bool
    best_step: int
    values: np.ndarray
    grad_norms: np.ndarray
    skipped: np.ndarray
    theta_final: np.ndarray
    eval_steps: np.ndarray
    eval_values: np.ndarray


def refine(score_fn: Callable, theta0, spec: ParamSpec, *, steps: int = 100, lr: float = 0.05,
           clip_norm: float = 1.0, n_perturb: int = 0, perturb_scale: float = 0.0, key=None,
           exact_fn: Callable | None = None, maximize: bool = True, eval_every: int | None = None,
           progress: bool = False) -> RefineResult:
    """Gradient refinement in z space (bounds hold) with ``optax.chain(clip_by_global_norm,
    adam)``.

    ``score_fn(theta (n_free,)) -> ()`` is a smooth, differentiable objective, *ascended* when
    ``maximize`` (a loss is descended with ``maximize=False``). ``n_perturb > 0`` averages value
    and gradient over ``z + perturb_scale * N(0, I)`` (Gaussian smoothing in z units, against
    contact roughness); samples with non-finite gradients are dropped and a step with none left
    is skipped (parameters and Adam state unchanged). ``exact_fn(theta (k, n_free)) -> (k,)``
    (batched, same direction as ``score_fn``; e.g. the CMA fitness) scores theta0 and every
    ``eval_every``-th iterate (default ``max(1, steps // 16)``, plus the last); without it
    ``score_fn`` at the unperturbed point is used. The caller keeps ``theta`` only if
    ``improved``.
    """
    lo, hi = jnp.asarray(spec.lower()), jnp.asarray(spec.upper())
    sign = 1.0 if maximize else -1.0
    key = jax.random.PRNGKey(0) if key is None else key
    tx = optax.chain(optax.clip_by_global_norm(clip_norm), optax.adam(lr))
    z = to_unbounded(jnp.asarray(theta0, jnp.float32), lo, hi)
    opt = tx.init(z)

    def one(zz):
        return sign * score_fn(to_bounded(zz, lo, hi))

    @jax.jit
    def step(z, opt, k):
        if n_perturb > 0:
            zs = z + perturb_scale * jax.random.normal(k, (n_perturb,) + z.shape)
        else:
            zs = z[None]
        v, g = jax.vmap(jax.value_and_grad(one))(zs)
        ok = jnp.isfinite(v) & jnp.all(jnp.isfinite(g), axis=-1)
        n_ok = jnp.sum(ok)
        g = jnp.sum(jnp.where(ok[:, None], g, 0.0), 0) / jnp.maximum(n_ok, 1)
        v = jnp.where(n_ok > 0, jnp.sum(jnp.where(ok, v, 0.0)) / jnp.maximum(n_ok, 1), jnp.nan)
        gnorm = optax.tree.norm(g)
        good = (n_ok > 0) & jnp.isfinite(gnorm)
        upd, opt_new = tx.update(-g, opt, z)                  # optax descends: ascend sign * score
        z_new = jnp.where(good, optax.apply_updates(z, upd), z)
        opt_new = jax.tree.map(lambda a, b: jnp.where(good, a, b), opt_new, opt)
        return z_new, opt_new, sign * v, gnorm, ~good

    every = eval_every or max(1, steps // 16)
    values, gnorms, skipped, snaps, snap_steps = [], [], [], [], []
    it = range(steps)
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(it, desc="refine")
    for i in it:
        z, opt, v, gn, sk = step(z, opt, jax.random.fold_in(key, i))
        values.append(float(v)), gnorms.append(float(gn)), skipped.append(bool(sk))
        if (i + 1) % every == 0 or i == steps - 1:
            snaps.append(np.asarray(to_bounded(z, lo, hi))), snap_steps.append(i + 1)

    theta0 = np.asarray(theta0, np.float32)
    cands = np.stack([theta0] + snaps)
    if exact_fn is not None:
        ex = np.asarray(exact_fn(jnp.asarray(cands)), np.float64).reshape(len(cands))
    else:
        ex = np.asarray(jax.vmap(lambda t: score_fn(t))(jnp.asarray(cands)), np.float64)
    ex_signed = np.where(np.isfinite(ex), sign * ex, -np.inf)
    j = int(np.argmax(ex_signed))
    improved = bool(ex_signed[j] > ex_signed[0]) and j > 0
    if not improved:
        j = 0
    return RefineResult(cands[j], float(ex[j]), float(ex[0]), improved, snap_steps[j - 1] if j > 0 else -1,
                        np.array(values), np.array(gnorms), np.array(skipped), np.asarray(to_bounded(z, lo, hi)),
                        np.array(snap_steps), ex[1:])


# -- settings (resolved by the scenario from its config) --------------------------------------
class RefineSettings(NamedTuple):
    """Plain settings of one refinement: ``steps`` Adam steps, ``lr`` Adam step in z units,
    ``duration_s`` differentiated horizon [s], ``n_perturb`` / ``perturb_scale`` Gaussian
    smoothing (perturbations per step, scale in z units), ``clip`` global gradient-norm clip."""

    steps: int
    lr: float
    duration_s: float
    n_perturb: int
    perturb_scale: float
    clip: float = 1.0


#: The refinement default of every problem class (docs/gradients.md): off, with a short
#: horizon if switched on. The evidence per class: held (single_joint@1s): reverse-mode
#: gradients turn between points 1e-3 apart (cosine with the smoothed reference 0.03 +- 0.42),
#: smoothing blows them up, no estimator's Adam steps improved the loss; harness (openloop@2s,
#: joint6@2s): gradients as good as random (cosine 0.006 +- 0.14, 0.06 +- 0.33), no Adam step
#: beat the random direction, CMA-ES gained most; contact (human_walk@0.5s): plain reverse mode
#: is the best-aligned estimator (cosine 0.43 +- 0.03) and smoothing lowers it, but one Adam
#: step still did not raise the exact fitness. One default until a class differs.
REFINE_DEFAULT = RefineSettings(steps=0, lr=0.02, duration_s=0.5, n_perturb=0, perturb_scale=0.0)
DEFAULT_PERTURB_SCALE = 0.05   # z units, when n_perturb > 0 and no scale is given


def random_sign_baseline(exact_fn: Callable, theta0, spec: ParamSpec, n: int, step: float,
                         seed: int = 0, maximize: bool = True) -> dict:
    """The matched chance baseline of a refinement: a random sign walk in z from theta0 with
    ``step`` per coordinate per iterate (Adam's per-coordinate step size), ``n`` iterates
    scored by ``exact_fn(theta (n + 1, n_free)) -> (n + 1,)`` (theta0 first: the same batch
    shape as :func:`refine`'s exact scoring, so one compiled program serves both). Gain
    exactly as the refinement's: best iterate minus theta0 if it improves, else 0.
    Returns ``{"kind": "random_sign", "gain", "evaluations": n, "value0", "best"}``."""
    lo, hi = jnp.asarray(spec.lower()), jnp.asarray(spec.upper())
    z = np.asarray(to_unbounded(jnp.asarray(theta0, jnp.float32), lo, hi))
    rng = np.random.default_rng(seed)
    walk = np.cumsum(step * rng.choice([-1.0, 1.0], size=(n, z.size)), axis=0).astype(np.float32)
    cands = np.concatenate([np.asarray(theta0, np.float32)[None],
                            np.asarray(to_bounded(jnp.asarray(z[None] + walk), lo, hi))])
    v = np.asarray(exact_fn(jnp.asarray(cands)), np.float64).reshape(n + 1)
    sign = 1.0 if maximize else -1.0
    vs = np.where(np.isfinite(v), sign * v, -np.inf)
    j = int(np.argmax(vs[1:])) + 1 if n else 0
    gain = float(max(vs[j] - vs[0], 0.0)) if n and np.isfinite(vs[0]) else 0.0
    return {"kind": "random_sign", "gain": gain, "evaluations": int(n), "value0": float(v[0]),
            "best": float(v[j]) if n else float(v[0]), "step": float(step), "seed": int(seed)}
