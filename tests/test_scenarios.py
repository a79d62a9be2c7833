"""Scenarios as data in the batch (mjxgait.scenario.scenarios, the ``scen`` rows of
mjxgait.body.sim): the reductions against their formulas, the rows against the config keys
they stand for, and the rollout of a scenario row against the rollout of the config it
stands for (pushes: sim.push_*; slope: load_model's tilted gravity; start speed)."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait import build_experiment, load_config
from mjxgait.body.sim import SCENARIO_FIELDS
from mjxgait.scenario import scenarios as scn
from mjxgait.scenario.config import ConfigError

F = {f: i for i, f in enumerate(SCENARIO_FIELDS)}


def test_reductions_follow_their_formulas():
    fits = jnp.array([[1.0, 2.0, 3.0], [0.5, 4.0, 1.0], [2.0, 0.0, 5.0]])      # (S=3, B=3), row 0 nominal
    failed = jnp.zeros((3, 3), bool)
    f, _ = scn.reduce_scores(fits, failed, "min")
    np.testing.assert_array_equal(f, [0.5, 0.0, 1.0])
    f, _ = scn.reduce_scores(fits, failed, "mean")
    np.testing.assert_allclose(f, np.mean(np.asarray(fits), axis=0), rtol=1e-6)
    f, _ = scn.reduce_scores(fits, failed, "weighted", 0.25)
    want = 0.25 * np.asarray(fits)[0] + 0.75 * np.mean(np.asarray(fits)[1:], axis=0)
    np.testing.assert_allclose(f, want, rtol=1e-6)
    f, fl = scn.reduce_scores(fits, failed.at[1, 2].set(True).at[2, 0].set(False), "mean")
    assert np.isnan(f[2]) and bool(fl[2]) and not bool(fl[0])               # a failure in any scenario fails it
    f, fl = scn.reduce_scores(fits.at[2, 1].set(jnp.inf), failed, "min")
    assert np.isnan(f[1]) and bool(fl[1])


def test_rows_stand_for_their_config_keys():
    cfg = load_config(None, ["sim.push_force=50.0", 'scenarios.extra=[{name="up", slope_deg=2.0}, '
                             '{name="rest", init_speed=0.0}, {name="kick", push_force=100.0, push_interval_s=4.0}]'])
    names, rows = scn.scenario_rows(cfg, np.array([0.0, 0.0, -9.81]), 1.2)
    assert names == ("nominal", "up", "rest", "kick")
    np.testing.assert_allclose(rows[0], [0.0, 50.0, 0.2, 3.0, 2.0, 0.0, 0.0, -9.81], rtol=1e-6)
    s = np.deg2rad(2.0)
    np.testing.assert_allclose(rows[1, F["gravity_x"]:], [-9.81 * np.sin(s), 0.0, -9.81 * np.cos(s)], rtol=1e-6)
    assert rows[2, F["speed_offset"]] == pytest.approx(-1.2)                # from rest: the start's speed removed
    assert rows[3, F["push_force"]] == 100.0 and rows[3, F["push_interval_s"]] == 4.0
    assert rows[3, F["push_start_s"]] == 3.0                                 # unset keys keep the nominal value


@pytest.mark.parametrize("bad, match", [
    ('[{name="x", wind=1.0}]', "unknown key scenarios.extra\\[0\\].wind"),
    ('[{slope_deg="steep"}]', "must be a finite number"),
    ('[{slope_deg=30.0}]', "slope_deg must be in"),
    ('[{speed_offset=0.1, init_speed=0.0}]', "not both"),
    ('[{push_interval_s=0.0}]', "push_interval_s > 0"),
])
def test_bad_scenarios_are_one_error_line(bad, match):
    cfg = load_config(None, [f"scenarios.extra={bad}"])
    with pytest.raises(ConfigError, match=match):
        scn.check_tables(cfg.scenarios.extra)


def test_scenario_section_validation():
    with pytest.raises(ConfigError, match="scenarios.reduce"):
        load_config(None, ["scenarios.reduce=max"])
    with pytest.raises(ConfigError, match="must be a table"):
        load_config(None, ["scenarios.extra=[1.0]"])


OV = ["duration_s=0.4", "objective.skip_s=0.1", "sim.push_start_s=0.1", "sim.push_interval_s=0.2",
      "sim.push_duration_s=0.05"]


@pytest.fixture(scope="module")
def scenario_batch():
    """One compiled rollout (batch 1) run on the nominal row and three scenario rows (push,
    slope, faster start) of the default config's parameters, and the reference rollouts of the
    configs they stand for. (Batched together, the rows would not be comparable with the
    references to better than 1e-2 m: a batch rounds differently from a lone rollout.)"""
    ex = build_experiment(load_config(None, OV))
    th = ex.initial_theta()[None].astype(np.float32)
    _, rows = scn.scenario_rows(ex.cfg.with_({"scenarios.extra": [
        {"push_force": 80.0}, {"slope_deg": 3.0}, {"speed_offset": 0.3}]}), np.asarray(ex.gm.mj_model.opt.gravity), 0.0)

    run = jax.jit(lambda row: ex.rollout(th, scen=row).traj.pelvis_pos[0])     # one program, any row
    out = [np.asarray(run(jnp.asarray(r))) for r in rows]
    ref = {}
    for name, extra in (("push", ["sim.push_force=80.0"]), ("slope", ["sim.slope_deg=3.0"]),
                        ("fast", ["sim.init_speed=0.3"])):
        e = build_experiment(load_config(None, OV + extra))
        ref[name] = np.asarray(jax.jit(e.rollout)(th).traj.pelvis_pos[0])
    base = np.asarray(jax.jit(ex.rollout)(th).traj.pelvis_pos[0])
    return out, ref, base


@pytest.mark.slow
def test_scenario_rows_reproduce_the_configs_they_stand_for(scenario_batch):
    out, ref, base = scenario_batch
    d = {"nominal": np.max(np.abs(out[0] - base))}
    d.update({name: np.max(np.abs(out[i] - ref[name])) for i, name in ((1, "push"), (2, "slope"), (3, "fast"))})
    moved = {name: np.max(np.abs(out[i] - base)) for i, name in ((1, "push"), (2, "slope"), (3, "fast"))}
    print("max |scenario - config| [m]:", d, "max |scenario - nominal| [m]:", moved)
    # the scenario is data (traced), the config's values are constants XLA folds, and the
    # scenario's start is made consistent by mjx.forward (float32) where the config's comes
    # from MuJoCo C (float64): rounding-level differences, grown by 0.4 s of contact dynamics
    # to ~1e-3 m (a 2-ms slope rollout of the same row as a constant is bit-equal: seen)
    for name, v in d.items():
        assert v < 3e-3, name
    for name, v in moved.items():
        assert v > 3 * max(d.values()), f"{name} must change the motion more than the rounding does"
