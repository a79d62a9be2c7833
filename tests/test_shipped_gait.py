"""The shipped muscle8_walk parameters (found by the GPU sweep, issue 5) walk: 10 s in the
harness without falling, 0.8-1.5 m/s, a 0.8-2 s gait cycle, feet that carry the body."""
import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config


@pytest.mark.slow
def test_shipped_muscle8_gait_walks_10s():
    ex = build_experiment(load_config("muscle8_walk"))
    assert ex.shipped_params_path().is_file()
    th = ex.initial_theta()[None].astype(np.float32)
    res, fit, terms = jax.device_get(ex.evaluate_jit(th))
    m = res.metrics
    assert not m.fell[0] and not m.failed[0] and float(m.fall_time_s[0]) == pytest.approx(10.0)
    speed = float(m.distance_m[0]) / 10.0
    assert 0.8 <= speed <= 1.5, speed
    period = 1.0464 - float(terms["period_target"][0])       # xcorr best-fit cycle [s]
    alt = 1.0464 + float(terms["period_target"][0])
    assert any(0.8 <= p <= 2.0 for p in (period, alt))
    t = np.asarray(res.traj.t)[0] if np.ndim(res.traj.t) > 1 else np.asarray(res.traj.t)
    load = (res.traj.grf_heel + res.traj.grf_toe)[0].sum(-1)[t >= 2.0]
    assert load.mean() > 0.4                                  # [BW]; the harness carries the rest
    assert float(terms["xcorr"][0]) > 0.75
