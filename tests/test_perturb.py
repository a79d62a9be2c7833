"""Robustness inputs: SCONE's push protocol (sim.push_force) and the ground slope (gravity
tilted in the sagittal plane, load_model(slope_deg=...))."""
import numpy as np
import pytest

from mjxgait.body import model as mdl
from mjxgait.body.sim import push_force
from mjxgait.scenario.config import load_config

PUSH = (100.0, 0.2, 3.0, 2.0)


@pytest.mark.parametrize("t, f", [(0.0, 0.0), (2.99, 0.0), (3.0, -100.0), (3.19, -100.0), (3.21, 0.0),
                                  (5.05, 100.0), (7.1, -100.0), (9.15, 100.0), (9.3, 0.0), (29.1, 100.0)])
def test_push_protocol_backward_at_3s_forward_at_5s(t, f):
    assert float(push_force(PUSH, np.float32(t))) == f


def test_slope_tilts_gravity_and_keeps_its_size():
    flat = mdl.load_model("gait2d_walk")
    up = mdl.load_model("gait2d_walk", slope_deg=2.0)
    g = np.asarray(up.mj_model.opt.gravity)
    np.testing.assert_allclose(np.linalg.norm(g), np.linalg.norm(flat.mj_model.opt.gravity), rtol=1e-12)
    np.testing.assert_allclose(g, 9.81 * np.array([-np.sin(np.deg2rad(2)), 0, -np.cos(np.deg2rad(2))]), rtol=1e-6)


def test_push_configs_follow_the_tutorial():
    for name, parent in (("human_walk_push", "human_walk"), ("human_walk_cpg_push", "human_walk_cpg")):
        c = load_config(name)
        assert c.duration_s == 30.0 and not c.harness.enabled and c.controller == load_config(parent).controller
        assert (c.sim.push_force, c.sim.push_duration_s, c.sim.push_start_s, c.sim.push_interval_s) == PUSH
