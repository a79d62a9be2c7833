"""Islands (mjxgait.search.islands) and the portfolio driver (mjxgait.search.portfolio) on
analytic fitnesses, no physics: K islands in one batch follow exactly K separate runs, a
chained resume equals an unbroken run, a best that does not reproduce is never reported."""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.core.params import Param, ParamSpec
from mjxgait.search import islands as isl
from mjxgait.search.checkpoint import CheckpointError
from mjxgait.search.cmaes import CMAConfig
from mjxgait.search.driver import run_cmaes
from mjxgait.search.portfolio import PORTFOLIO_COLUMNS, run_portfolio

N = 5
SPEC = ParamSpec(tuple(Param(f"x{i}", 0.2 * i - 0.3, -2.0, 2.0, True, "") for i in range(N)))
CFG = CMAConfig(population=8, generations=12, sigma_init=0.2, restarts=2, stall_generations=3,
                restart_mode="same", restart_from="random")
STARTS = [isl.IslandStart(3, None, 0.2, "defaults"),
          isl.IslandStart(11, np.full(N, 0.5, np.float32), 0.1, "half"),
          isl.IslandStart(7, np.linspace(-1, 1, N).astype(np.float32), 0.3, "line")]
TARGET = jnp.asarray(np.linspace(0.3, -0.4, N), jnp.float32)


def _rosen(row):
    x = row - TARGET + 1.0
    return -jnp.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def rosen_fitness(theta, island=None):
    """Minus a shifted Rosenbrock function (higher is better), one row at a time: XLA's
    vectorised arithmetic over a (24, n) batch can round one candidate differently from a
    (8, n) batch (seen: 1 ulp), which is a property of the fitness, not of the search; the
    row-by-row map gives every candidate the same program whatever the batch. ``island``
    (the island of each candidate) is not needed: every island has the same objective."""
    return jax.lax.map(_rosen, theta), jnp.zeros(theta.shape[0], bool), {"sim_s": jnp.ones(theta.shape[0])}


COL = {c: i for i, c in enumerate(PORTFOLIO_COLUMNS)}


def test_islands_follow_separate_runs_exactly():
    """Each of K islands in one batch is, bit for bit, a separate one-island run with its seed
    and start; and a one-island run is CMA-ES as run_cmaes runs it (same first generation up
    to float32 rounding: run_cmaes fuses ask, fitness and tell into one XLA program)."""
    res = run_portfolio(rosen_fitness, SPEC, CFG, STARTS)
    assert res.generations == CFG.generations and res.stop_reason == "generations"
    assert any(m["restart"] for m in res.islands)                     # restarts exercised
    for k, s in enumerate(STARTS):
        one = run_portfolio(rosen_fitness, SPEC, CFG, [s])
        rows = res.history[res.history[:, COL["island"]] == k]
        keep = [i for i, n in enumerate(PORTFOLIO_COLUMNS) if n not in ("wall_s", "island")]
        np.testing.assert_array_equal(rows[:, keep], one.history[:, keep])
        for x, y in zip(jax_leaves(res.states[k]), jax_leaves(one.states[0])):
            np.testing.assert_array_equal(x, y)
        assert res.islands[k]["best_score"] == one.islands[0]["best_score"]
        assert res.islands[k]["best_theta"] == one.islands[0]["best_theta"]
        ref = run_cmaes(
            rosen_fitness, SPEC, dataclasses.replace(isl.island_config(CFG, s), generations=1), theta0=s.mean,
            progress=False)
        assert rows[0, COL["best"]] == pytest.approx(ref.history[0, 1], rel=1e-5)


def test_islands_differ_and_improve():
    res = run_portfolio(rosen_fitness, SPEC, CFG, STARTS)
    firsts = [res.history[res.history[:, COL["island"]] == k][0, COL["best"]] for k in range(3)]
    assert len(set(firsts)) == 3
    assert all(m["best_score"] > f for m, f in zip(res.islands, firsts))


def test_chained_resume_is_bit_identical(tmp_path):
    whole = run_portfolio(rosen_fitness, SPEC, CFG, STARTS)
    ck = tmp_path / "portfolio.npz"
    a = run_portfolio(rosen_fitness, SPEC, dataclasses.replace(CFG, generations=5), STARTS, checkpoint=ck)
    assert a.generations == 5
    b = run_portfolio(rosen_fitness, SPEC, dataclasses.replace(CFG, generations=9), STARTS, checkpoint=ck,
                      resume=True)
    c = run_portfolio(rosen_fitness, SPEC, CFG, STARTS, checkpoint=ck, resume=True)
    assert len(c.calls) == 3 and [x["generations"] for x in c.calls] == [5, 4, 3]
    keep = [i for i, n in enumerate(PORTFOLIO_COLUMNS) if n != "wall_s"]
    np.testing.assert_array_equal(c.history[:, keep], whole.history[:, keep])
    for x, y in zip(jax_leaves(c.states), jax_leaves(whole.states)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(np.asarray(c.keys), np.asarray(whole.keys))
    assert [m["best_theta"] for m in c.islands] == [m["best_theta"] for m in whole.islands]
    with pytest.raises(CheckpointError):                        # another portfolio's checkpoint
        run_portfolio(rosen_fitness, SPEC, CFG, STARTS[:2], checkpoint=ck, resume=True)


def jax_leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_a_best_that_does_not_reproduce_is_never_reported():
    """A lucky batch: candidates at odd batch positions score 100 more in the batch than
    they really do. The verified best never carries such a score."""
    def lucky(theta, island):
        f, failed, terms = rosen_fitness(theta)
        luck = jnp.where(jnp.arange(theta.shape[0]) % 2 == 1, 100.0, 0.0)
        return f + luck, failed, terms

    def verify(theta, mask):
        return rosen_fitness(theta)[0]

    res = run_portfolio(lucky, SPEC, CFG, STARTS, verify_fn=verify, verify_tol=1e-3)
    for m in res.islands:
        assert m["proposed"] > 0 and m["reproduced"] < m["proposed"]
        if m["best_theta"] is not None:
            truth = float(rosen_fitness(jnp.asarray([m["best_theta"]], jnp.float32))[0][0])
            assert m["best_score"] == pytest.approx(truth, abs=1e-6)
            assert m["best_batch_score"] <= m["best_score"] + 1e-3          # it kept its score
    no_check = run_portfolio(lucky, SPEC, CFG, STARTS)       # without verification the luck shows
    assert max(m["best_score"] for m in no_check.islands) > max(m["best_score"] for m in res.islands) + 50


def test_budget_stops_before_the_next_generation(tmp_path):
    res = run_portfolio(rosen_fitness, SPEC, dataclasses.replace(CFG, generations=10_000), STARTS,
                        checkpoint=tmp_path / "c.npz", budget_s=1.0)
    assert res.stop_reason == "budget" and 1 < res.generations < 10_000
    assert res.calls[-1]["wall_s"] < 3.0
