"""The muscle models inside the rollout: ``rigid`` (the default) is bit-identical to the
rollout before the muscle protocol existed, and ``compliant`` (elastic ankle tendons,
``human_walk_compliant``) walks with finite states, sensors that read the fibres, and a
metabolic record that grows."""
import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config

#: human_walk, 0.3 s, shipped parameters, under constraints.txt on the CPU backend at XLA's
#: default level: final qpos and three sums, as float.hex, per CPU (conftest.cpu_id). First
#: recorded on commit 42aaf75 (before mjxgait.body.muscle) on CI's CPU; recorded again
#: 2026-12-24 on the CPU below, where those bits differ in the last places (XLA's CPU code
#: differs between CPUs). On a CPU with no recording the test skips; the shipped rigid gait's
#: re-simulation (tests/test_shipped_params.py) checks the same rollout within tolerance on any CPU.
RIGID_0_3S = {
    "AuthenticAMD AMD EPYC family 25 model 1 65d684e5": {
        "qpos": ['0x1.6441880000000p-2', '0x1.b3e55c0000000p-1', '-0x1.9c42720000000p-4', '0x1.887f360000000p-1',
                 '-0x1.24be880000000p+0', '0x1.ad27b00000000p-4', '0x1.2ef9e60000000p-7', '-0x1.02ba240000000p+0', '-0x1.0edac40000000p-2'],
        "force": "0x1.3f75a6ae08a00p+7", "act": "0x1.a7f24ec44c000p+7", "angles": "-0x1.a0bc6a5f20000p+4"},
}


def _locked() -> bool:
    from conftest import locked
    return locked(("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy"))


@pytest.mark.full_check   # 40 s; CI re-simulates the rigid human_walk file in test_shipped_params
def test_rigid_rollout_bit_identical_to_before_the_muscle_protocol(request):
    if jax.default_backend() != "cpu" or not _locked():
        pytest.skip("values recorded on the CPU backend under constraints.txt")
    from conftest import recorded_here, rerun_at_default_xla
    rec = recorded_here(RIGID_0_3S)
    if rerun_at_default_xla(request):
        return
    ex = build_experiment(load_config("human_walk").with_(duration_s=0.3))
    assert ex.cfg.muscle.model == "rigid" and len(ex.gm.compliant) == 0
    res = jax.jit(ex.rollout)(ex.initial_theta()[None].astype(np.float32))
    h = lambda a: [float(x).hex() for x in np.asarray(a, np.float32).ravel()]  # noqa: E731
    s = lambda a: float(np.asarray(a[0]).sum(dtype=np.float64)).hex()  # noqa: E731
    assert h(res.qpos[0, -1]) == rec["qpos"]
    assert s(res.traj.muscle_force) == rec["force"] and s(res.traj.activation) == rec["act"]
    assert s(res.traj.joint_angle) == rec["angles"]


def test_compliant_ankle_muscles_walk_in_the_rollout():
    ex = build_experiment(load_config("human_walk_compliant").with_(duration_s=1.0))
    gm = ex.gm
    assert sorted(gm.compliant.tolist()) == [6, 7, 8, 15, 16, 17]       # gastroc, soleus, tib_ant
    res = jax.device_get(jax.jit(ex.rollout)(ex.initial_theta()[None].astype(np.float32)))
    m, tr = res.metrics, res.traj
    assert not m.failed[0] and not m.fell[0] and float(m.distance_m[0]) > 0.7
    f = tr.muscle_force[0]
    assert np.all(np.isfinite(f)) and np.all(f >= 0)
    assert f[:, 7].max() > 0.3            # soleus carries body weight in stance [F_max]
    e = tr.metabolic_energy[0]
    assert np.all(np.diff(e) > 0)         # at least the basal rate
    basal = 1.2 * gm.body_weight / 9.81
    assert basal * 0.95 < float(m.metabolic_j[0]) < 40 * basal
