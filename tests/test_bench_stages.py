"""Per-stage profile of mjx.step (bench --profile-stages) at a tiny size: every stage of the
pipeline is timed, times are positive and finite, and the stages add up to the order of the
whole step (loose: isolated stages lose the fusion of the full step). No speed asserts."""
import pytest

from mjxgait.benchmarks import common as bench_common
from mjxgait.benchmarks import stages as bench_stages


@pytest.fixture(scope="module")
def prof():
    ex = bench_common.experiment(None, ["controller.arch=openloop", "harness.enabled=true"], 0.05)
    return bench_stages.profile_stages(ex, 2, n_steps=4, reps=1, warmup_s=0.01,
                                       controller=False, variants=False, log=lambda *a, **k: None)


@pytest.mark.slow
@pytest.mark.full_check          # 113 s of compiles on 2 cores: out of CI's 20-minute budget
def test_every_stage_timed(prof):
    names = [r["name"] for r in prof["rows"] if r["kind"] == "stage"]
    assert names == list(bench_stages.STAGES)
    for r in prof["rows"]:
        assert r["wall_s"] > 0 and r["us_per_step"] > 0 and r["finite"], r
        # every stage writes something, except the position/velocity sensor stages: gait2d
        # has only touch sensors, which MJX computes in sensor_acc
        assert r["n_written"] > 0 or r["name"] in ("sensor_pos", "sensor_vel"), r["name"]
    floors = {r["name"] for r in prof["rows"] if r["kind"] == "floor"}
    assert "pendulum mjx.step (1 DoF)" in floors
    assert abs(sum(r["share_of_stage_sum"] for r in prof["rows"] if r["kind"] == "stage") - 1) < 1e-9
    # the isolated stages cost at least a sizeable part of the step and not absurdly more
    assert 0.3 < prof["sum_over_full"] < 50, prof["sum_over_full"]


def test_read_written_sets():
    """The jaxpr-based read/write sets of a stage: kinematics reads qpos and writes xpos but
    never qvel; euler writes qpos and qvel."""
    import jax
    import numpy as np
    from mujoco.mjx._src import forward, smooth

    from mjxgait.body.model import load_model
    gm = load_model("gait2d")
    d = gm.make_data()
    leaves, _ = jax.tree_util.tree_flatten_with_path(d)
    names = [jax.tree_util.keystr(p) for p, _ in leaves]
    idx = {n: i for i, n in enumerate(names)}
    r, w = bench_stages._read_written(smooth.kinematics, gm.mjx_model, d)
    assert idx[".qpos"] in r and idx[".xpos"] in w and idx[".qvel"] not in w and idx[".qvel"] not in r
    r, w = bench_stages._read_written(forward.euler, gm.mjx_model, d)
    assert idx[".qpos"] in w and idx[".qvel"] in w
    assert np.all(np.isfinite(d.qpos))
