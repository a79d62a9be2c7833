"""Issue 23: SCONE's published GH2010 gait (f0914m.GH2010v7.S10CW.D10, the 29 controller
numbers of 2846_0.518_0.517.par in sweeps/params/scone_gait10.json) from SCONE's initial
state (sweeps/init_states/scone_gait10.json) on h0914, re-simulated for 3 s: no fall, no
harness, feet loaded, both legs stepping. One compile (the 3-s rollout); the start state and
SCONE's objective are checked on the same run."""
import json

import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config
from mjxgait.scenario.config import SWEEPS_DIR


def test_init_state_file_is_scone_numbers():
    doc = json.loads((SWEEPS_DIR / "init_states" / "scone_gait10.json").read_text())
    # InitStateGait10.sto row 0 + the .par offsets (tilt -0.0336387 - 0.053292522)
    assert doc["qpos"]["pelvis_tilt"] == pytest.approx(-0.086931222)
    assert doc["qvel"]["pelvis_tx"] == 1.0
    assert doc["contact_load"] == 0.2
    assert "InitStateGait10.sto" in doc["meta"]["source"]
    par = json.loads((SWEEPS_DIR / "params" / "scone_gait10.json").read_text())
    assert len(par["params"]) == 29 and "2846_0.518_0.517.par" in par["meta"]["source"]


def test_init_state_pelvis_height_follows_fixtkstate():
    from mjxgait.body import init_state
    ex = build_experiment(load_config("scone_gait10"))
    d = init_state.init_state_mjdata(ex.gm, ex.sim_cfg)
    # SCONE's FixTkState (0.1-m steps, bisection to 10 % of 0.2 BW) on our contact; OpenSim
    # 4.6's Hunt-Crossley gives 0.9389765 m with 0.219 BW (the same bisection step)
    assert float(d.qpos[ex.gm.pelvis_qpos[1]]) == pytest.approx(0.9389765, abs=1e-6)
    assert abs(init_state.contact_load(ex.gm, d) - 0.2) <= 0.02
    assert float(d.qvel[ex.gm.pelvis_qvel[0]]) == 1.0
    m = ex.gm.mj_model
    act = {m.actuator(i).name: d.act[m.actuator_actadr[i]] for i in range(m.nu) if m.actuator_actadr[i] >= 0}
    assert act["iliopsoas_l"] == pytest.approx(0.398868)


@pytest.mark.slow
def test_scone_gait10_walks_3s():
    from mjxgait.analysis import scone_measure
    ex = build_experiment(load_config("scone_gait10").with_(duration_s=3.0))
    th = ex.initial_theta()[None].astype(np.float32)
    res = jax.device_get(jax.jit(ex.rollout)(th))
    m = res.metrics
    assert not bool(m.fell[0]) and not bool(m.failed[0])
    assert float(m.fall_time_s[0]) == pytest.approx(3.0)
    t = np.asarray(res.traj.t)[0]
    load = np.asarray(res.traj.grf_heel + res.traj.grf_toe)[0]     # (T, 2) [BW]
    late = t >= 1.0
    assert 0.8 < load[late].sum(-1).mean() < 1.2                    # no harness: the feet carry it
    for leg in range(2):                                            # each leg loads and unloads
        assert load[late, leg].max() > 0.5 and load[late, leg].min() < 0.05
    assert float(m.distance_m[0]) > 1.5                             # moving forward (~0.9 m/s)
    one = jax.tree_util.tree_map(lambda a: np.asarray(a)[0], res)
    sc = scone_measure.from_rollout(ex, one)
    assert not sc["terminated"] and sc["t_end"] == pytest.approx(3.0)
    assert np.isfinite(sc["total"]) and sc["effort_cot"] > 0


def test_push_config_is_tutorial_4c():
    from mjxgait.body import sim
    ex = build_experiment(load_config("scone_gait10_push"))
    assert ex.sim_cfg.push == (100.0, 0.2, 3.0, 2.0, -0.15, 0.35)
    assert ex.cfg.duration_s == 30.0 and ex.cfg.sim.scone_measure == "gait05"
    # backward at 3 s, forward at 5 s, backward again at 7 s; 0.2 s each
    f = [float(sim.push_force(ex.sim_cfg.push, t)) for t in (2.99, 3.1, 3.25, 5.1, 7.1, 9.1)]
    assert f == [0.0, -100.0, 0.0, 100.0, -100.0, 100.0]
