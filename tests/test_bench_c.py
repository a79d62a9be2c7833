"""The closed-loop MuJoCo C peer of bench (c_closed_loop): its readout is the package's own
(mjxgait.body.model.sensors and the harness wrench on the C fields moved into an mjx.Data),
and its closed loop follows the MJX rollout of the same controller."""
import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import batch as mjbatch
from mujoco import mjx

from mjxgait.benchmarks import c_peer
from mjxgait.benchmarks import common as bench_common
from mjxgait.benchmarks import kernels as bench
from mjxgait.body import model as mdl
from mjxgait.body.sim import pose_qpos

CFG = list(bench.DEFAULT_SET)          # the bench default: 8-CPG network + gait2d + harness


@pytest.fixture(scope="module")
def ex():
    return bench_common.experiment(None, CFG, 0.05)


@pytest.mark.parametrize("follow", ["com", "feet", "pelvis"])
def test_c_readout_equals_mjx_readout(ex, follow):
    """Sensors and harness wrench of a C state (MuJoCo C forward, fields moved into an
    mjx.Data) equal those of mjx.forward on the same state (f64 C vs f32 MJX)."""
    harness = dataclasses.replace(ex.sim_cfg.harness, follow=follow)
    exf = dataclasses.replace(ex, sim_cfg=dataclasses.replace(ex.sim_cfg, harness=harness))
    gm, m = ex.gm, ex.gm.mj_model
    names = c_peer.readout_fields(gm, harness)
    assert ("geom_xpos" in names) == (follow == "feet")      # the trace finds what is read
    d = mujoco.MjData(m)
    d.qpos[:] = pose_qpos(gm, "walk")
    rng = np.random.default_rng(0)
    d.qvel[:] = 0.3 * rng.standard_normal(m.nv)
    d.act[:] = rng.uniform(0.05, 0.6, m.na)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    row = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, row, spec)
    sim = mjbatch.Batch(m, nsim=2, nthread=1)
    sim.state[:] = row
    read = c_peer.bind_readout(exf, sim)
    sim.forward()
    sc, wc = jax.device_get(read())
    dx = jax.jit(mjx.forward)(gm.mjx_model, mjx.put_data(m, d, impl="jax"))
    sj = mdl.sensors(gm, dx)
    wj = c_peer._readout_fn(gm, harness)(dx)[1]
    assert float(np.max(np.asarray(sj.grf_heel) + np.asarray(sj.grf_toe))) > 0.05  # a loaded foot
    assert float(np.abs(wj).max()) > 10.0                                          # a pulling harness
    for name in sc._fields:
        a, b = np.asarray(getattr(sc, name)), np.asarray(getattr(sj, name))
        tol = 0.02 if name.startswith("grf") else 2e-3
        np.testing.assert_allclose(a[0], b, atol=tol, rtol=1e-3, err_msg=name)
        np.testing.assert_array_equal(a[0], a[1])
    np.testing.assert_allclose(wc[0], wj, rtol=1e-3, atol=0.05)


def _gap(ex, n=2):
    """Max |C - MJX| joint angle [rad] per 10-ms record sample, (n_records,), and pelvis [m]."""
    th = bench_common.thetas(ex, n)
    P = np.asarray(ex.expand(jnp.asarray(th)))
    res = jax.jit(ex.rollout)(jnp.asarray(th))
    assert not bool(np.any(np.asarray(res.metrics.fell)))
    q_mjx = np.asarray(res.traj.joint_angle)                  # (2, 5, 6) at 10 ms
    assert np.max(np.abs(q_mjx[:, -1] - q_mjx[:, 0])) > 0.05  # the test can see a difference
    c = c_peer.closed_loop_c(ex, P, nthread=2, duration=0.05)
    ticks = int(round(ex.sim_cfg.record_dt / ex.sim_cfg.control_dt))
    q_c = np.swapaxes(c["joint_angle"][ticks - 1::ticks], 0, 1)
    x_c = np.swapaxes(c["pelvis_pos"][ticks - 1::ticks], 0, 1)
    assert q_c.shape == q_mjx.shape
    return (np.max(np.abs(q_c - q_mjx), axis=(0, 2)),
            np.max(np.abs(x_c - np.asarray(res.traj.pelvis_pos)), axis=(0, 2)))


@pytest.mark.full_check       # two 50-ms closed loops (MJX compile + C), 40 s at -O0
def test_closed_loop_c_follows_mjx(ex):
    """The gap is the solver, not the peer. With a converged contact solve (30 Newton and
    30 line-search iterations) C and MJX agree to 3.6e-7 rad over 50 ms (measured), so
    readout, warm start, harness and timing are exact. With gait2d's own unconverged solve
    (1 iteration, 4 line-search steps), MJX (f32) and C (f64) take different partial
    steps, and the controller's thresholds amplify that: 4e-7 rad for 20 ms, then 0.0075 /
    0.08 / 0.13 rad at 30 / 40 / 50 ms (measured). The bound below holds that behaviour.
    The earlier peer's 0.10-rad gap also came from ``mujoco.rollout`` dropping the warm
    start every tick (``mjSTATE_FULLPHYSICS`` lacks it; see mjxgait.benchmarks.c_peer)."""
    conv = bench_common.experiment(None, CFG + ["sim.iterations=30", "sim.ls_iterations=30"], 0.05)
    q, x = _gap(conv)
    assert q.max() < 1e-5 and x.max() < 1e-5, (q, x)
    q, x = _gap(ex)
    assert q[:2].max() < 1e-5, q              # exact until the unconverged solves part
    assert q.max() < 0.3 and x.max() < 0.01, (q, x)
