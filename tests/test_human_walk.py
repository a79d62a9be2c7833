"""The shipped harness-free human_walk gait (issue 12 item 8): re-simulated for 5 s on the
CPU, it does not fall, its feet carry the body, each foot's stance is in a human range and
there is no flight phase, measured with the chatter-proof events of mjxgait.analysis.gait."""
import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config
from mjxgait.analysis import gait


@pytest.mark.slow
def test_shipped_human_walk_walks_5s_without_harness():
    cfg = load_config("human_walk", ["duration_s=5.0", "objective.skip_s=1.0"])
    assert not cfg.harness.enabled
    ex = build_experiment(cfg)
    assert ex.shipped_params_path().is_file()
    th = ex.initial_theta()[None].astype(np.float32)
    res, _, _ = jax.device_get(ex.evaluate_jit(th))
    assert not res.metrics.fell[0] and not res.metrics.failed[0]
    m = gait.measures_from_trajectory(res.traj, skip_s=1.0)
    d = gait.gait_dict(gait.GaitMeasures(*(np.asarray(v)[0] for v in m)), fell=False)
    assert d["foot_load_bw"] >= 0.9, d["foot_load_bw"]
    assert d["flight_fraction"] <= 0.02, d["flight_fraction"]
    for s in d["stance_fraction"]:
        assert s is not None and 0.5 <= s <= 0.75, d["stance_fraction"]
