"""Robust scoring over perturbed starts (objective.robust_starts): the reduction, and that the
starts really differ while the unperturbed one equals the nominal rollout."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait import build_experiment, load_config
from mjxgait.scenario.config import ConfigError
from mjxgait.scenario.experiment import reduce_starts


def test_reduce_starts_min_mean_and_failures():
    fits = jnp.array([[1.0, 2.0, 3.0], [0.5, 4.0, jnp.nan]])          # (S=2, B=3)
    terms = {"failed": jnp.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), "distance": jnp.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]])}
    f, t = reduce_starts(fits, terms, "min")
    assert float(f[0]) == 0.5 and np.isnan(f[1]) and np.isnan(f[2])    # a failed or NaN start fails it
    np.testing.assert_allclose(t["failed"], [0, 1, 1])
    np.testing.assert_allclose(t["distance"], [2.0, 2.0, 2.0])
    f, _ = reduce_starts(fits, terms, "mean")
    assert float(f[0]) == 0.75


def test_robust_config_validation():
    with pytest.raises(ConfigError, match="robust_starts"):
        load_config(None, ["objective.robust_starts=0"])
    with pytest.raises(ConfigError, match="robust_reduce"):
        load_config(None, ["objective.robust_reduce=max"])
    ex = build_experiment(load_config(None, ["objective.robust_starts=3", "objective.robust_speed=0.2"]))
    np.testing.assert_allclose(ex.start_offsets(), [-0.2, 0.0, 0.2])


@pytest.mark.slow
@pytest.mark.full_check          # 160 s on 2 cores: out of CI's 20-minute budget
def test_start_scores_perturb_the_start():
    ov = ["duration_s=0.3", "objective.skip_s=0.1"]
    ex = build_experiment(load_config(None, ov + ["objective.robust_starts=3", "objective.robust_speed=0.3"]))
    th = ex.initial_theta()[None].astype(np.float32)
    fits, terms = jax.device_get(jax.jit(ex.start_scores)(th))
    assert fits.shape == (3, 1) and np.all(np.isfinite(fits))
    d = terms["distance"][:, 0]
    assert d[2] - d[0] > 0.05                     # +0.3 m/s start travels further than -0.3 m/s
    nominal = build_experiment(load_config(None, ov))
    _, fit0, terms0 = jax.device_get(nominal.evaluate_jit(th))
    np.testing.assert_allclose(d[1], terms0["distance"][0], atol=2e-3)   # the 0-offset start = nominal
    np.testing.assert_allclose(fits[1, 0], fit0[0], atol=2e-3)
    f, _ = jax.device_get(jax.jit(ex.robust_score)(th))
    assert float(f[0]) == pytest.approx(float(fits.min()))
