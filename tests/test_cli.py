"""The public CLIs: clear errors for bad input, the sweep's outputs, resume == uninterrupted."""
import json

import numpy as np
import pytest

from mjxgait.cli import simulate, sweep

TINY = ["duration_s=0.3", "objective.skip_s=0.1", "optimizer.population=4", "output.video=false",
        "output.figures=false"]


def test_unknown_key_exits_clearly(capsys):
    assert sweep.main(["--set", "optimizer.populaton=8"]) == 2
    err = capsys.readouterr().err
    assert "unknown config key" in err and "Traceback" not in err


def test_missing_config_and_params(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)                 # the default --out is runs/... under the cwd
    assert simulate.main(["no_such_config"]) == 2
    assert "config not found" in capsys.readouterr().err
    assert simulate.main(["default", "--params", str(tmp_path / "none.json")]) == 2
    assert "not found" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()     # a failed run leaves no empty folder


@pytest.mark.parametrize("doc, msg", [
    ({"params": {"ol.period": 1.0, "bogus.name": 1.0}}, "unknown parameter"),
    ({"params": {"ol.period": float("nan")}}, "not finite"),
    ({"params": {"ol.period": 99.0}}, "out of bounds"),
])
def test_bad_parameter_files(tmp_path, capsys, doc, msg):
    p = tmp_path / "p.json"
    p.write_text(json.dumps(doc))
    assert simulate.main(["default", "--params", str(p), "--out", str(tmp_path / "o")]) == 2
    assert msg in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_resume_requires_checkpoint(tmp_path, capsys):
    assert sweep.main(["--resume", str(tmp_path)]) == 2
    assert "no config.toml" in capsys.readouterr().err


@pytest.mark.slow
def test_sweep_outputs_and_resume_equals_uninterrupted(tmp_path, monkeypatch, capsys):
    full, part = tmp_path / "full", tmp_path / "part"
    assert sweep.main(["--quiet", "--out", str(full), *sum([["--set", s] for s in TINY + ["optimizer.generations=3", "output.figures=true"]], [])]) == 0
    s = json.loads((full / "summary.json").read_text())
    for k in ("best_score", "generations", "population", "wall_s", "sim_seconds", "best_params"):
        assert k in s
    assert s["generations"] == 3 and s["population"] == 4
    assert s["seed"] == 0 and s["code_version"] and s["units"]["wall_s"].startswith("s")
    assert json.loads(open(s["best_params"]).read())["params"]
    assert (full / "history.csv").is_file() and (full / "best" / "trajectory.npz").is_file()
    for fig in ("score_history.png", "best/joint_angles.png", "best/ground_forces.png", "best/pelvis.png",
                "best/muscles.png"):
        assert (full / fig).stat().st_size > 1000, fig
    best = json.loads((full / "best" / "summary.json").read_text())
    for k in ("distance_m", "speed_m_s", "fell", "fall_time_s", "duration_s", "period_s", "cpg_frequency_hz",
              "xcorr", "xcorr_signals"):
        assert k in best, k
    npz = np.load(full / "best" / "trajectory.npz")
    for k in ("t", "pelvis_x", "pelvis_z", "pelvis_vx", "trunk_angle", "joint_names", "joint_angles",
              "muscle_names", "excitation", "activation", "grf_heel", "grf_toe"):
        assert k in npz.files, k
    # the last generation's population: candidates, fitness, objective terms, parameter names
    pop = np.load(full / "population.npz")
    assert pop["theta"].shape == (4, s["n_free"]) and pop["theta"].dtype == np.float32
    assert pop["fitness"].shape == pop["failed"].shape == (4,) and int(pop["generation"]) == 3
    assert len(set(pop["names"])) == s["n_free"] and set(pop["names"]) <= set(json.loads(open(s["best_params"]).read())["params"])
    assert np.all(np.isfinite(pop["fitness"][~pop["failed"]]))
    terms = [k for k in pop.files if k.startswith("term.")]
    assert {"term.xcorr", "term.distance"} <= set(terms) and all(pop[k].shape == (4,) for k in terms)
    # Ctrl-C inside generation 1 (before any generation ended): the generation-0 checkpoint
    # is there, the message names the real folder, and the resumed run (here also extended
    # from 2 to 3 generations) equals the uninterrupted one
    from mjxgait.search import driver

    def ctrl_c(*a, **k):
        def generation(state, key):
            raise KeyboardInterrupt
        return generation

    with monkeypatch.context() as m:
        m.setattr(driver, "make_generation", ctrl_c)
        capsys.readouterr()
        assert sweep.main(["--quiet", "--out", str(part), *sum([["--set", s] for s in TINY + ["optimizer.generations=2"]], [])]) == 130
    assert f"--resume {part}" in capsys.readouterr().err
    assert (part / "checkpoint.npz").is_file()
    assert sweep.main(["--quiet", "--resume", str(part), "--set", "optimizer.generations=3"]) == 0
    a = np.loadtxt(full / "history.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(part / "history.csv", delimiter=",", skiprows=1)
    cols = [0, 1, 2, 3, 4, 6]                 # all but wall time
    np.testing.assert_array_equal(a[:, cols], b[:, cols])
    pp = np.load(part / "population.npz")
    assert np.array_equal(pp["theta"], pop["theta"]) and np.array_equal(pp["fitness"], pop["fitness"], equal_nan=True)
    pa = json.loads((full / "best_params.json").read_text())["params"]
    pb = json.loads((part / "best_params.json").read_text())["params"]
    assert pa == pb
    # the folder of a run refuses a fresh start over it
    assert sweep.main(["--quiet", "--out", str(full)]) == 2
    # the Python API is the command: the same search (``--set`` strings and ``a__b`` keywords
    # alike), nothing written without ``out``
    import mjxgait
    monkeypatch.chdir(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    r = mjxgait.run_sweep("default", sets=[x for x in TINY if not x.startswith("optimizer.")],
                          optimizer__population=4, optimizer__generations=3, progress=False, video=False)
    assert r.out is None and sorted(tmp_path.rglob("*")) == before
    np.testing.assert_array_equal(r.history[:, cols], a[:, cols])
    assert r.best_params == pa and r.best_score == pytest.approx(s["best_score"], rel=1e-6)
    assert r.summary["generations"] == 3 and r.summary["verdict"] == s["verdict"]


@pytest.mark.slow
def test_bench_reports_mjx_and_c_baseline(tmp_path):
    from mjxgait.cli import bench
    out = tmp_path / "bench.json"
    assert bench.main(["--batch", "2", "--steps", "20", "--reps", "1", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["info"]["arch"] == "muscle8" and r["info"]["physics_steps"] == 20
    row = r["mjx"][0]
    assert row["batch"] == 2 and row["env_steps_s"] > 0 and row["compile_s"] >= 0
    assert r["mujoco_c"]["finite"] and r["mujoco_c"]["env_steps_s"] > 0
    assert r["ratio_best_mjx_over_c"] == pytest.approx(row["sim_s_per_s"] / r["mujoco_c"]["sim_s_per_s"])


@pytest.mark.slow
def test_simulate_writes_strict_summary(tmp_path, capsys):
    out = tmp_path / "sim"
    assert simulate.main(["default", "--no-video", "--no-figures", "--out", str(out),
                          "--set", "duration_s=0.3", "--set", "objective.skip_s=0.1"]) == 0
    s = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert s["params_source"] == "controller defaults" and s["wall_s"] > 0 and s["duration_s"] == pytest.approx(0.3)
    import mjxgait                             # the Python API: the same simulation, no files
    r = mjxgait.run_simulation("default", duration_s=0.3, objective__skip_s=0.1, progress=False,
                               figures=False, video=False)
    assert r.out is None and r.params_source == s["params_source"]
    for k in ("distance_m", "xcorr", "fell", "verdict"):
        assert r.summary[k] == s[k], k
    assert s["seed"] == 0 and s["code_version"] and s["units"]["distance_m"] == "m"
    import mujoco
    import jax
    assert s["versions"]["mujoco"] == mujoco.__version__ == s["versions"]["mujoco-mjx"]
    assert s["versions"]["jax"] == jax.__version__
    cap = capsys.readouterr()
    assert "xcorr" in cap.out and "[mjxgait]" not in cap.out          # progress goes to stderr
    # compiled here, or loaded from the program cache that an earlier run in this cache stored
    assert ("compiling" in cap.err or "from the program cache" in cap.err) and "simulating" in cap.err
    g = s["gait"]                              # SPEC keys of the robust gait measures
    for k in ("stance_fraction", "double_support", "flight_fraction", "onsets_per_stride", "foot_load_bw",
              "harness_load_bw", "grf_peaks_bw", "knee_lr_flexion_deg", "trunk_lean_deg", "cadence_steps_min",
              "stride_length_m", "joints", "acceptance"):
        assert k in g, k
    assert s["period_s"] == g["period_s"] is None and g["acceptance"]["all_pass"] is False   # no stride in 0.3 s
    # bands named after their measure; those a 0.3-s run cannot measure say so
    acc = g["acceptance"]
    assert acc["knee_lr_flexion"]["result"] == "not measurable" and acc["knee_lr_flexion"]["pass"] is None
    assert "knee_lr_flexion_deg" in acc["knee_lr_flexion"] and "value" not in acc["knee_lr_flexion"]
    assert acc["no_fall"]["fell"] is s["fell"] and acc["no_fall"]["pass"] is (not s["fell"])
    assert "knee_lr_flexion" in s["bands"]["not_measurable"]
    assert cap.out.splitlines()[-1] == f"verdict: {s['verdict']}"
    assert f"of {sum(len(v) for v in s['bands'].values())} bands pass" in s["verdict"]
