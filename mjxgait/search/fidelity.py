"""Multi-fidelity evaluation of a generation: simulate in time stages, continue only the best.

A population of B candidates is simulated to the first stage boundary, scored on that
partial trajectory (the configured objective, ``skip_s`` shortened to a quarter of the
stage), and only the best ``ceil(keep_i B)`` continue, fallen and failed candidates
ranked last. Their full rollout state (MJX data, sensors, controller state, counters:
the rollout's carry) is gathered into the smaller fixed-shape batch and advanced to
the next boundary, and so on to the full duration. So a generation costs
``sum_i B_i (t_i - t_{i-1})`` simulated seconds instead of ``B T`` (reported per candidate as
the term ``sim_s``), and fallen candidates are compacted out at every boundary.

Fitness of eliminated candidates keeps CMA-ES's ranking consistent: with ``f0`` the worst
finite final fitness of the survivors, a candidate eliminated at boundary ``i`` of ``S - 1``
gets ``f0 - 1 - (S - 2 - i) + 0.5 (1 - r / n_i)``, ``r`` its rank among the ``n_i``
eliminated there by partial score: below every survivor, below everyone eliminated later,
ordered within its stage. Failed candidates (non-finite) stay NaN (the optimiser's worst).
With every ``keep = 1`` the result equals the full evaluation (tested bit for bit).

The search sees only functions: :func:`staged` takes the per-candidate ``start`` /
``advance`` and the batch ``score`` / ``alive`` callables; the scenario builds them from its
rollout and objective (:meth:`mjxgait.scenario.experiment.Experiment.staged_score`).
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np


def stage_bounds(stages_s, duration_s: float, record_dt: float) -> tuple[int, ...]:
    """Record-sample index of every stage end, the full length last (static ints)."""
    n_total = int(round(duration_s / record_dt))
    b = [int(round(s / record_dt)) for s in stages_s] + [n_total]
    if any(x <= 0 for x in b) or any(b2 <= b1 for b1, b2 in zip(b, b[1:])):
        raise ValueError(f"fidelity stages {list(stages_s)} must increase within (0, {duration_s}) s")
    return tuple(b)


def stage_sizes(population: int, keep) -> tuple[int, ...]:
    """Batch size of every stage: the population, then ceil(keep_i * population)."""
    sizes = [population] + [max(1, math.ceil(k * population)) for k in keep]
    if any(s2 > s1 for s1, s2 in zip(sizes, sizes[1:])):
        raise ValueError(f"fidelity keep fractions {list(keep)} must not increase")
    return tuple(sizes)


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda x: x[idx], tree)


def _cat(a, b):
    return jax.tree_util.tree_map(lambda x, y: jnp.concatenate([x, y], axis=1), a, b)


def staged(P, *, start, advance, score, alive, bounds, sizes, record_dt, groups: int = 1):
    """The staged evaluation on any dynamics (testable without MJX).

    P (B, ...) per-candidate inputs (full parameter vectors, or blocks of them); ``start(p) ->
    carry`` and ``advance(p, carry, n) -> (carry, traj)`` per candidate (vmapped here), traj a
    pytree with time on axis 0; ``score(carry_batch, traj_batch (B_i, t, ...), n_samples,
    last, P_i) -> (fit, terms)`` with ``P_i`` the surviving candidates' inputs; ``alive(carry_batch)
    -> (B_i,) bool``; bounds: stage ends in samples; sizes: batch per stage (per group).

    ``groups`` > 1: the batch is ``groups`` equal blocks (the islands of a portfolio), ranked
    and cut separately: each keeps its own best ``sizes[i]`` at stage ``i``, and its eliminated
    candidates rank below its own survivors (the module docstring's rule, per group)."""
    B = P.shape[0]
    G = int(groups)
    if B % G:
        raise ValueError(f"staged: batch {B} does not split into {G} groups")
    n_g = B // G
    S = len(bounds)
    idx = jnp.arange(B)
    carry, traj, prev = jax.vmap(start)(P), None, 0
    fit_out = jnp.full((B,), jnp.nan, jnp.float32)
    terms_out, elim = None, []
    for i, nb in enumerate(bounds):
        carry, tr = jax.vmap(lambda p, c, n=nb - prev: advance(p, c, n))(P[idx], carry)
        traj = tr if traj is None else _cat(traj, tr)
        last = i == S - 1
        fit, terms = score(carry, traj, nb, last, P[idx])
        terms = dict(terms, sim_s=jnp.full(fit.shape, nb * record_dt, jnp.float32),
                     stage=jnp.full(fit.shape, i + 1.0, jnp.float32))
        if terms_out is None:
            terms_out = {k: jnp.zeros((B,), jnp.float32) for k in terms}
        if last:
            fit_out = fit_out.at[idx].set(fit)
            terms_out = {k: v.at[idx].set(terms[k]) for k, v in terms_out.items()}
            break
        ok = jnp.isfinite(fit)
        group = jnp.where(ok, jnp.where(alive(carry), 0, 1), 2)       # alive, fallen, failed
        m = fit.shape[0] // G                                           # current size per group
        k_keep = max(1, sizes[i + 1] // G) if G > 1 else sizes[i + 1]
        order = jax.vmap(lambda f, g: jnp.lexsort((-f, g)))(
            jnp.where(ok, fit, 0.0).reshape(G, m), group.reshape(G, m))
        order = order + (jnp.arange(G) * m)[:, None]
        keep_pos, drop_pos = order[:, :k_keep].reshape(-1), order[:, k_keep:].reshape(-1)
        n_drop = m - k_keep
        band = 0.5 * (1.0 - jnp.arange(n_drop, dtype=jnp.float32) / max(n_drop, 1))
        band = jnp.tile(band, G)
        elim.append((idx[drop_pos], jnp.where(ok[drop_pos], band - 1.0 - (S - 2 - i), jnp.nan)))
        terms_out = {k: v.at[idx[drop_pos]].set(terms[k][drop_pos]) for k, v in terms_out.items()}
        idx, carry, traj, prev = idx[keep_pos], _take(carry, keep_pos), _take(traj, keep_pos), nb
    final = fit_out[idx].reshape(G, -1)
    f0 = jnp.where(jnp.any(jnp.isfinite(final), axis=1), jnp.nanmin(jnp.where(jnp.isfinite(final), final, jnp.nan),
                                                                   axis=1), 0.0)       # per group
    for where, rel in elim:
        fit_out = fit_out.at[where].set(f0[where // n_g] + rel)
    return fit_out, terms_out


def group_sizes(population: int, keep, groups: int = 1) -> tuple[int, ...]:
    """:func:`stage_sizes` for a batch of ``groups`` equal groups cut separately: every
    group keeps ``ceil(keep_i * population / groups)``; the totals per stage."""
    per = stage_sizes(population // groups, keep)
    return tuple(groups * s for s in per)


def simulated_seconds(population: int, duration_s: float, stages_s=(), keep=()) -> float:
    """Simulated seconds one generation computes (static; = population x duration when off)."""
    ends = list(stages_s) + [duration_s]
    sizes = stage_sizes(population, keep) if stages_s else (population,)
    return float(sum(n * (t1 - t0) for n, t0, t1 in zip(sizes, [0.0] + ends[:-1], ends)))


def active_stages(stages_s, keep, duration_s: float) -> tuple[tuple, tuple]:
    """The stages (and their keep fractions) that end before ``duration_s``: a shorter run
    (e.g. ``--set duration_s=4`` on a CPU) drops the later ones."""
    pairs = [(float(s), float(k)) for s, k in zip(stages_s, keep) if float(s) < duration_s - 1e-9]
    return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)


def check_fidelity(stages_s, keep, duration_s: float, record_dt: float) -> None:
    """Raise ValueError unless the stages and keep fractions are valid (stages at or past
    ``duration_s`` are ignored, see :func:`active_stages`)."""
    if len(stages_s) != len(keep):
        raise ValueError(f"optimizer.fidelity: {len(stages_s)} stages but {len(keep)} keep fractions")
    stages_s, keep = active_stages(stages_s, keep, duration_s)
    if any(not 0.0 < float(k) <= 1.0 for k in keep):
        raise ValueError(f"optimizer.fidelity.keep must be in (0, 1], got {list(keep)}")
    stage_bounds(stages_s, duration_s, record_dt)
    if not np.all(np.diff(np.asarray([1.0, *keep], float)) <= 0):
        raise ValueError(f"optimizer.fidelity.keep must not increase, got {list(keep)}")
