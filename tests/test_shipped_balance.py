"""The shipped `balance` parameters (reflexes alone, no harness, gait2d_walk; thesis §5.5)
stand from the nominal start and from the ±0.1 m/s starts the sweep scores.

CI re-simulates only 4 s of each start on the CPU (one compiled program, 3 rollouts); the
12-s stands are measured with `simulate balance --set duration_s=12` in docs/gallery.md.
The parameter sets shipped before fall within 4 s: the gait2d set at 1.55 s from the
-0.1 m/s start on gait2d_walk, and this set with the TA length gain at its old bound
(G_TA 4.9, offset 0.594) at 2.5-3.0 s, so this test can fail."""
import jax
import numpy as np
import pytest

from mjxgait import build_experiment, load_config

DURATION_S = 4.0


@pytest.mark.slow
def test_shipped_balance_stands_from_three_starts():
    cfg = load_config("balance", [f"duration_s={DURATION_S}"])
    assert cfg.model == "gait2d_walk" and not cfg.harness.enabled
    ex = build_experiment(cfg)
    assert ex.shipped_params_path().is_file()
    th = ex.spec.load(ex.shipped_params_path(), allow_missing=False)[None].astype(np.float32)
    assert np.allclose(ex.start_offsets(), [-0.1, 0.0, 0.1])
    fits, terms = jax.device_get(jax.jit(ex.start_scores)(th))
    assert not np.any(terms["failed"])
    upright_s = np.asarray(terms["alive"])[:, 0] * DURATION_S           # (3,) per start
    assert np.all(upright_s >= DURATION_S - 0.011), upright_s          # upright to the end
    # quiet: the trunk stays within 0.3 rad of vertical (RMS term, higher is better)
    assert np.all(np.asarray(terms["trunk"])[:, 0] > -0.3), terms["trunk"]
