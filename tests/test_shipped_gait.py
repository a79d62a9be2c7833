"""The muscle8_walk parameters found by the GPU sweep (H100) walk: 10 s in the harness without
falling, 0.8-1.5 m/s, a 0.8-2 s gait cycle, feet that carry the body. The file is retired
(sweeps/retired/README.md: its distance spreads by 5.9 % under start jitter, so it is not
shipped); its 10 jittered runs all walk the 10 s (12.5-13.3 m), inside this test's loose
bounds. It is the one muscle8 rollout CI runs at full length."""
from pathlib import Path

import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config
from mjxgait.analysis.rhythm import dominant_frequency


@pytest.mark.slow
def test_shipped_muscle8_gait_walks_10s():
    ex = build_experiment(load_config("muscle8_walk"))
    retired = Path(__file__).resolve().parents[1] / "sweeps" / "retired" / "muscle8_walk.json"
    th = ex.spec.load(retired)[None].astype(np.float32)
    res, fit, terms = jax.device_get(ex.evaluate_jit(th))
    m = res.metrics
    assert not m.fell[0] and not m.failed[0] and float(m.fall_time_s[0]) == pytest.approx(10.0)
    speed = float(m.distance_m[0]) / 10.0
    assert 0.8 <= speed <= 1.5, speed
    t = np.asarray(res.traj.t)[0] if np.ndim(res.traj.t) > 1 else np.asarray(res.traj.t)
    dt = float(t[1] - t[0])
    # the body's gait cycle: dominant frequency of the right hip angle after 2 s (the contact
    # events chatter, and the xcorr period grid is 0.8-2 s by construction)
    f_hip = dominant_frequency(np.asarray(res.traj.joint_angle)[0, :, 0], dt, skip=int(2.0 / dt))
    assert 0.8 <= 1.0 / f_hip <= 2.0, f_hip
    load = (res.traj.grf_heel + res.traj.grf_toe)[0].sum(-1)[t >= 2.0]
    assert load.mean() > 0.4                                  # [BW]; the harness carries the rest
    assert float(terms["xcorr"][0]) > 0.75
