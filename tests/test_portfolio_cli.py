"""``python -m mjxgait.portfolio`` and ``mjxgait.run_portfolio`` on the physics, tiny: the run
folder's files, a chained resume equal to an unbroken run, per-island objectives and
scenarios in one batch, the export, and one ``error:`` line for each bad input."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from mjxgait.cli.api.portfolio import FILES, export_island, run_portfolio
from mjxgait.scenario.config import ConfigError

TINY = ["duration_s=0.3", "objective.skip_s=0.1", "optimizer.population=4", "optimizer.islands=2",
        "optimizer.verify_every=1",
        'optimizer.island_overrides=[{target_speed=0.2, speed_band=[0.1, 0.3]}, '
        '{target_speed=0.6, speed_band=[0.5, 0.7], weights={speed_band=1.0}}]',
        'scenarios.extra=[{name="push", push_force=60.0, push_start_s=0.1, push_interval_s=1.0}]']


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "mjxgait.portfolio", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """An unbroken 2-generation portfolio, and one of 1 generation resumed to 2."""
    root = tmp_path_factory.mktemp("portfolio")
    whole = run_portfolio("default", root / "whole", sets=TINY + ["optimizer.generations=2"], progress=False)
    run_portfolio("default", root / "chained", sets=TINY + ["optimizer.generations=1"], progress=False)
    chained = run_portfolio(None, root / "chained", sets=["optimizer.generations=2"], resume=True, progress=False)
    return root, whole, chained


@pytest.mark.slow
def test_run_folder_and_chained_resume(runs):
    root, whole, chained = runs
    assert sorted(p.name for p in (root / "whole").iterdir()) == sorted(FILES)
    keep = [i for i in range(whole.result.history.shape[1]) if i != 6]          # all but wall_s
    np.testing.assert_array_equal(chained.result.history[:, keep], whole.result.history[:, keep])
    assert [m["best_theta"] for m in chained.result.islands] == [m["best_theta"] for m in whole.result.islands]
    s = json.loads((root / "chained" / "summary.json").read_text())
    assert [c["generations"] for c in s["calls"]] == [1, 1] and s["calls"][1]["resumed"]
    assert s["rollouts_per_generation"] == 2 * 4 * 2 and s["scenarios"] == ["nominal", "push"]
    for c in s["calls"]:
        assert c["device"].startswith("cpu") and c["wall_s"] > 0 and c["sim_s"] > 0
    rows = list(csv.DictReader(open(root / "whole" / "islands.csv")))
    assert [float(r["target_speed"]) for r in rows] == pytest.approx([0.2, 0.6])
    assert all(int(r["reproduced"]) <= int(r["proposed"]) for r in rows)


@pytest.mark.slow
def test_islands_have_their_own_objective():
    """The same parameters in both islands, scored in one batch: with the mean over the
    scenarios, island 1's fitness is island 0's plus its speed_band term (weight 1.0, which
    island 0 does not weigh), the term being -(relu(0.5 - v) + relu(v - 0.7)) per scenario."""
    import jax
    from mjxgait import build_experiment, load_config
    from mjxgait.scenario.portfolio_problem import build_portfolio
    ex = build_experiment(load_config(None, TINY + ["scenarios.reduce=mean"]))
    pp = build_portfolio(ex)
    theta = np.repeat(ex.initial_theta()[None], 8, axis=0).astype(np.float32)
    island = np.repeat(np.arange(2, dtype=np.int32), 4)
    fit, failed, terms = jax.device_get(jax.jit(pp.fitness_fn)(theta, island))
    assert not failed.any() and pp.terms == ("distance", "speed_band", "xcorr")
    np.testing.assert_allclose(fit[4:] - fit[:4], terms["speed_band"][4:], atol=1e-5)
    assert np.all(terms["speed_band"][4:] < 0)                    # this gait is outside [0.5, 0.7] m/s
    np.testing.assert_allclose(fit[:4], fit[0])                   # one candidate, one score, whatever its place
    # the verification scores the same thing outside the batch (island 1's proposal alone,
    # with island 1's objective). A lone rollout rounds differently from a batch of 8, and
    # contact amplifies it (seen: 0.0060 of 0.60 after 0.3 s), so the check is that the
    # difference is far below what the other island's objective would make (its speed_band term)
    v = jax.device_get(pp.verify_fn(theta[[0, 4]], np.array([False, True])))
    assert np.isnan(v[0]) and np.isfinite(v[1])
    assert abs(v[1] - fit[4]) < 0.1 * abs(fit[4] - fit[0]), (v[1], fit[4], fit[0])


@pytest.mark.slow
def test_export_writes_a_loadable_parameter_file(runs, tmp_path):
    root, whole, _ = runs
    k = next(i for i, m in enumerate(whole.result.islands) if m["best_theta"] is not None)
    p = export_island(root / "whole", k, tmp_path / "island.json")
    doc = json.loads(p.read_text())
    assert doc["meta"]["island"] == whole.result.islands[k]["label"]
    np.testing.assert_allclose([doc["params"][n] for n in whole.best_params[k]["params"]],
                               list(whole.best_params[k]["params"].values()), rtol=1e-6)


def test_an_island_key_that_changes_shapes_is_one_error_line(tmp_path):
    r = cli("default", "--out", str(tmp_path / "x"), "--set", "optimizer.islands=2",
            "--set", "optimizer.island_overrides=[{population=8}]")
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode != 0 and lines[-1].startswith("error:") and "compiled program" in lines[-1]
    assert not (tmp_path / "x").exists()                                   # nothing written


def test_bad_inputs_are_one_error_line(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "portfolio.npz").write_bytes(b"")
    for args, want in ((("default", "--out", str(tmp_path / "run")), "already holds a portfolio"),
                       (("--resume", str(tmp_path / "nothing")), "no config.toml/portfolio.npz"),
                       (("default", "--budget-s", "-1"), "--budget-s must be > 0"),
                       (("default", "--set", 'scenarios.extra=[{wind=1.0}]', "--out", str(tmp_path / "w")),
                        "unknown key scenarios.extra[0].wind"),
                       (("--export", "0", str(tmp_path / "f.json")), "--export needs")):
        r = cli(*args)
        last = [x for x in r.stderr.splitlines() if x.strip()][-1]
        assert r.returncode != 0 and last.startswith("error:") and want in last, (args, r.stderr[-500:])
    with pytest.raises(ConfigError, match="robust_starts"):
        run_portfolio("default", None, sets=["objective.robust_starts=3"], progress=False)


PORTFOLIO_CONFIGS = sorted(p.stem for p in (__import__("pathlib").Path(__file__).resolve().parents[1] / "sweeps")
                           .glob("*_portfolio.toml"))


@pytest.mark.parametrize("name", PORTFOLIO_CONFIGS)
def test_shipped_portfolio_configs_build(name):
    """Every shipped portfolio config resolves to its islands, objectives and scenario rows
    (nothing compiled): three target speeds, the six scenarios, starts that exist."""
    from mjxgait import build_experiment, load_config
    from mjxgait.scenario.portfolio_problem import build_portfolio
    ex = build_experiment(load_config(name))
    pp = build_portfolio(ex)
    assert len(pp.starts) == ex.cfg.optimizer.islands and len({s.seed for s in pp.starts}) == len(pp.starts)
    assert sorted(set(np.round(pp.objectives[:, -3], 3))) == [0.8, 1.2, 1.6]
    assert pp.scenario_names == ("nominal", "push", "fast_start", "slow_start", "uphill", "downhill")
    assert pp.scenario_rows.shape == (6, 8) and np.all(np.isfinite(pp.scenario_rows))
    assert any(s.mean is not None for s in pp.starts) and any(s.mean is None for s in pp.starts)


def test_sweep_refuses_portfolio_settings():
    from mjxgait import run_sweep
    with pytest.raises(ConfigError, match="portfolio settings"):
        run_sweep("human_walk_compliant_portfolio", None, progress=False)


def test_gpu_runbook_returns_tars_resumes_and_ends(tmp_path):
    """scripts/research/gpu/portfolio.sh with a stub interpreter (no jax): one tar and one log
    per config, the carried tar taken as a resume, and the call ends by itself (a bare
    ``wait`` also waited for the log's tee and hung a real H200 call to its 600-s limit)."""
    import os
    import shutil
    import tarfile
    repo = __import__("pathlib").Path(__file__).resolve().parents[1]
    work = tmp_path / "repo"
    shutil.copytree(repo / "scripts", work / "scripts")
    stub = tmp_path / "py"
    stub.write_text("#!/usr/bin/env bash\n# stub: record the arguments, make the run folder\n"
                    "echo \"$@\" >> \"$STUB_LOG\"\n"
                    "out=''; prev=''; for a in \"$@\"; do [ \"$prev\" = --out ] || [ \"$prev\" = --resume ] && out=$a; prev=$a; done\n"
                    "mkdir -p \"$out\" && echo x > \"$out/summary.json\"\n")
    stub.chmod(0o755)
    (work / ".pfcarry").mkdir()
    carried = tmp_path / "b"
    (carried / "b").mkdir(parents=True)
    (carried / "b" / "portfolio.npz").write_text("x")
    with tarfile.open(work / ".pfcarry" / "b.tar", "w") as t:
        t.add(carried / "b", arcname="b")
    out = tmp_path / "out"
    out.mkdir()
    env = dict(os.environ, GPU_SETUP="none", PYTHON=str(stub), STUB_LOG=str(tmp_path / "args"),
               GPU_MEM_FRACTION="0.4", PF_ROOT=str(tmp_path / "pf"))
    r = subprocess.run(["bash", "scripts/research/gpu/portfolio.sh", str(out), "5", "a,b"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["a.log", "a.tar", "b.log", "b.tar", "call.log"]
    args = (tmp_path / "args").read_text().splitlines()
    assert any(f"mjxgait.portfolio a --out {tmp_path / 'pf' / 'a'}" in x for x in args)
    assert any(f"mjxgait.portfolio --resume {tmp_path / 'pf' / 'b'} --budget-s 5" in x for x in args)
    with tarfile.open(out / "b.tar") as t:
        assert "b/portfolio.npz" in t.getnames() and "b/summary.json" in t.getnames()
