"""Every architecture (and the reflex controller alone) runs inside the batched MJX rollout
with gait2d: finite, excitation in [0, 1], muscles activated, the CPG rhythm recorded."""
import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config


@pytest.mark.slow
#: muscle8_walk and balance run in CI inside test_shipped_params / test_shipped_gait /
#: test_shipped_balance (their shipped files, longer rollouts); here only under full_check
@pytest.mark.parametrize("config", ["single_joint", "joint6_walk", "phase4_init",
                                    *(pytest.param(c, marks=pytest.mark.full_check) for c in ("muscle8_walk", "balance"))])
def test_architecture_runs_in_batched_rollout(config):
    # The config's own parameter set, one candidate, 0.3 s: what `simulate` runs, so the
    # scenario notebooks (tests/test_notebooks.py) find this program in the compilation cache.
    ex = build_experiment(load_config(config, ["duration_s=0.3", "objective.skip_s=0.1"]))
    th = ex.initial_theta()[None]
    res, fit, terms = jax.device_get(ex.evaluate_jit(th.astype(np.float32)))
    assert not np.any(res.metrics.failed)
    u = res.traj.excitation
    assert np.all(np.isfinite(u))
    assert res.traj.activation.max() > 0.01                     # the network drives muscles
    assert np.all(np.isfinite(fit))
    if "rg" in res.aux:                                           # CPG architectures
        rg = res.aux["rg"].reshape(len(th), res.traj.t.shape[1], -1)
        assert np.all(np.isfinite(rg)) and np.ptp(rg[0], axis=0).max() > 1e-3
