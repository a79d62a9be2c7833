"""Multi-fidelity evaluation (mjxgait.search.fidelity): toy dynamics for the ranking logic, one MJX
check that the staged rollout equals the full one."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.search import fidelity as F

DT = 0.1


def toy(P, bounds, sizes):
    """Candidate p = (speed, fall time): x grows by speed*DT per sample until the fall."""
    def start(p):
        return {"x": jnp.float32(0.0), "alive": jnp.bool_(True), "k": jnp.int32(0)}

    def advance(p, c, n):
        def body(c, _):
            k = c["k"] + 1
            alive = c["alive"] & (k * DT < p[1])
            x = c["x"] + jnp.where(alive, p[0] * DT, 0.0)
            c = {"x": x, "alive": alive, "k": k}
            return c, {"x": x, "alive": alive}
        return jax.lax.scan(body, c, None, length=n)

    def score(carry, traj, n, last, p=None):
        return carry["x"] + 0.0 * traj["x"][:, -1], {"dist": carry["x"]}

    return F.staged(jnp.asarray(P, jnp.float32), start=start, advance=advance, score=score,
                    alive=lambda c: c["alive"], bounds=bounds, sizes=sizes, record_dt=DT)


P = np.array([[1.0, 99], [2.0, 99], [0.5, 99], [3.0, 0.35], [1.5, 99], [0.1, 99], [2.5, 99],
              [4.0, 0.15]], np.float32)


def test_keep_all_equals_full_evaluation():
    full, tf = toy(P, (20,), (8,))
    staged, ts = toy(P, (5, 10, 20), (8, 8, 8))
    np.testing.assert_array_equal(full, staged)
    np.testing.assert_array_equal(tf["dist"], ts["dist"])
    np.testing.assert_allclose(ts["sim_s"], 2.0)


def test_survivors_keep_full_scores_and_ranking_is_consistent():
    full, _ = toy(P, (20,), (8,))
    fit, terms = toy(P, (5, 10, 20), (8, 4, 2))
    stage = np.asarray(terms["stage"])
    surv = stage == 3
    assert surv.sum() == 2
    np.testing.assert_array_equal(np.asarray(fit)[surv], np.asarray(full)[surv])
    # fastest non-fallen walkers survive: speeds 2.5 and 2.0; the fallen fast ones were cut first
    assert set(np.flatnonzero(surv)) == {1, 6}
    assert set(np.flatnonzero(stage == 1)) == {3, 5, 7, 2}          # fallen last, then slowest
    f = np.asarray(fit)
    assert f[surv].min() > f[stage == 2].max() > f[stage == 2].min() > f[stage == 1].max()
    # within a stage the eliminated keep their partial order: 1.5 above 1.0
    assert f[4] > f[0]
    np.testing.assert_allclose(terms["sim_s"], np.where(stage == 3, 2.0, np.where(stage == 2, 1.0, 0.5)))
    # the generation's cost: 8 x 0.5 s + 4 x 0.5 s + 2 x 1 s = 8 s instead of 8 x 2 s
    assert F.simulated_seconds(8, 2.0, (0.5, 1.0), (0.5, 0.25)) == pytest.approx(8.0)
    assert float(np.sum(terms["sim_s"])) == pytest.approx(8.0)
    assert F.simulated_seconds(8, 2.0) == pytest.approx(16.0)


def test_failed_stay_nan_and_validation():
    Pn = P.copy()
    Pn[2, 0] = np.nan
    fit, terms = toy(Pn, (5, 20), (8, 4))
    assert np.isnan(np.asarray(fit)[2]) and np.sum(np.isnan(np.asarray(fit))) == 1
    with pytest.raises(ValueError):
        F.check_fidelity([2.0], [0.5, 0.2], 10.0, 0.01)
    with pytest.raises(ValueError):
        F.check_fidelity([5.0, 2.0], [0.5, 0.2], 10.0, 0.01)
    with pytest.raises(ValueError):
        F.check_fidelity([2.0, 5.0], [0.2, 0.5], 10.0, 0.01)
    with pytest.raises(ValueError):
        F.check_fidelity([2.0], [1.5], 10.0, 0.01)
    F.check_fidelity([2.0, 5.0], [0.5, 0.25], 10.0, 0.01)


@pytest.mark.full_check       # two rollout compiles; the staging logic itself is checked above without MJX
def test_staged_mjx_rollout_equals_full():
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    cfg = load_config(None, ["duration_s=0.2", "objective.skip_s=0.0"])
    ex = build_experiment(cfg)
    rng = np.random.default_rng(0)
    lo, hi = ex.spec.lower(), ex.spec.upper()
    theta = jnp.asarray(lo + (hi - lo) * rng.uniform(0.3, 0.7, (4, ex.spec.n_free)), jnp.float32)
    full = jax.jit(lambda th: ex.score(ex.rollout(th)))(theta)
    staged = jax.jit(lambda th: ex.staged_score(th, (0.1,), (1.0,)))(theta)
    np.testing.assert_array_equal(np.asarray(full[0]), np.asarray(staged[0]))
    np.testing.assert_array_equal(np.asarray(full[1]["distance"]), np.asarray(staged[1]["distance"]))


def test_stages_past_the_duration_are_dropped():
    assert F.active_stages([2.0, 5.0, 10.0], [0.3, 0.1, 0.05], 6.0) == ((2.0, 5.0), (0.3, 0.1))
    assert F.active_stages([2.0], [0.3], 2.0) == ((), ())
    F.check_fidelity([2.0, 5.0, 10.0], [0.3, 0.1, 0.05], 4.0, 0.01)      # a short CPU run is fine
