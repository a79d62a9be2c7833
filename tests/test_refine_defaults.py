"""The refinement default (mjxgait.search.refine.REFINE_DEFAULT), its resolution from a config
(mjxgait.scenario.runs.problem_class / refine_settings) and the sweep's refine summary with its
matched random-sign baseline."""
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait import load_config
from mjxgait.core.params import Param, ParamSpec
from mjxgait.scenario.runs import AUTO, problem_class, refine_settings
from mjxgait.search.refine import REFINE_DEFAULT, RefineSettings, random_sign_baseline


@pytest.mark.parametrize("name, cls", [("single_joint", "held"), ("default", "harness"),
                                       ("joint6_walk", "harness"), ("muscle8_walk", "harness"),
                                       ("human_walk", "contact"), ("human_walk_cpg", "contact"),
                                       ("balance", "contact")])
def test_problem_class_of_shipped_configs(name, cls):
    assert problem_class(load_config(name)) == cls


def test_class_rule_follows_harness_and_arch():
    assert problem_class(load_config("single_joint", ["harness.enabled=false"])) == "contact"
    assert problem_class(load_config("default", ["harness.enabled=false"])) == "contact"


def test_refine_settings_auto_and_explicit():
    cfg = load_config("human_walk", ["duration_s=0.3"])
    rs = refine_settings(cfg)
    d = REFINE_DEFAULT
    assert isinstance(rs, RefineSettings) and problem_class(cfg) == "contact"
    assert rs.steps == d.steps and rs.lr == d.lr
    assert rs.n_perturb == d.n_perturb and rs.perturb_scale == d.perturb_scale
    assert rs.duration_s == min(d.duration_s, 0.3)                       # capped at the run
    assert rs.clip == cfg.optimizer.refine_clip
    rs = refine_settings(load_config("human_walk", ["optimizer.refine_steps=7", "optimizer.refine_lr=0.5",
                                                    "optimizer.refine_perturb=0"]))
    assert (rs.steps, rs.lr, rs.n_perturb) == (7, 0.5, 0)
    rs = refine_settings(load_config("human_walk", ["optimizer.refine_perturb=3"]))
    assert rs.n_perturb == 3 and rs.perturb_scale == 0.05                 # the default scale
    rs = refine_settings(load_config("single_joint"))
    assert rs.steps == REFINE_DEFAULT.steps == 0                          # off in every class
    cfg = load_config("default")
    assert cfg.optimizer.refine_steps == AUTO["steps"]             # the embedded default is "auto"


def test_random_sign_baseline_counts_and_gain():
    spec = ParamSpec(tuple(Param(f"g.x{i}", 0.0, -1.0, 1.0) for i in range(5)))
    calls = []

    def exact(th):
        calls.append(th.shape)
        return -jnp.sum((th - 0.3) ** 2, axis=-1)

    b = random_sign_baseline(exact, np.zeros(5, np.float32), spec, n=6, step=0.1, seed=1)
    assert calls == [(7, 5)] and b["evaluations"] == 6 and b["kind"] == "random_sign"
    assert b["gain"] >= 0 and math.isfinite(b["gain"])
    assert b["gain"] == pytest.approx(max(b["best"] - b["value0"], 0.0))


@pytest.mark.slow
@pytest.mark.full_check
def test_sweep_summary_reports_refine_gain_and_baseline(tmp_path):
    from mjxgait import sweep
    out = tmp_path / "run"
    # the same run settings as tests/test_cli.py's TINY sweep: the generation and evaluation
    # programs come from the persistent compilation cache when that test compiled them first
    sets = ["duration_s=0.3", "objective.skip_s=0.1", "optimizer.population=4", "optimizer.generations=1",
            "output.video=false", "output.figures=false", "optimizer.refine_steps=2",
            "optimizer.refine_duration_s=0.2"]
    assert sweep.main(["--quiet", "--out", str(out), *sum([["--set", s] for s in sets], [])]) == 0
    s = json.loads((out / "summary.json").read_text())
    for k in ("best_score", "generations", "population", "wall_s", "sim_seconds", "best_params"):
        assert k in s                                                     # SPEC contract kept
    r = s["refine"]
    assert r["class"] == "harness" and r["steps"] == 2 and r["n_perturb"] == REFINE_DEFAULT.n_perturb
    assert r["evaluations"] >= 1 and r["gradient_rollouts"] == 2 * max(1, r["n_perturb"])
    b = r["baseline"]
    assert b["kind"] == "random_sign" and b["evaluations"] == r["evaluations"]
    for v in (r["gain"], b["gain"], r["exact_before"], r["exact_after"]):
        assert math.isfinite(v)
    assert r["gain"] >= 0 and b["gain"] >= 0 and isinstance(r["beats_baseline"], bool)
