"""``python -m mjxgait.thesis``: bad input gives one error line before any compile; the
experiment configs load over another gait (``base``) and use the gait's parameters; the
figures and tables come from a thesis.json (tests/test_thesis_measures.py holds the
measures; the full run is docs/results/thesis, about 13 min on a 2-core CPU)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from mjxgait.scenario.config import load_config

REPO = Path(__file__).resolve().parents[1]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "mjxgait.thesis", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, needle", [
    (["--only", "fog,bogus"], "--only: unknown experiment"),
    (["--params", "no/such.json"], "parameter file not found"),
    (["--gait", "no_such_gait"], "config not found"),
])
def test_bad_input_is_one_error_line(tmp_path, args, needle):
    r = _cli(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], r.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_existing_output_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.json").write_text("{}")
    r = _cli("--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and "not empty" in r.stderr
    assert (out / "thesis.json").read_text() == "{}"


def test_experiment_configs_run_over_another_gait():
    fog = load_config("human_fog")
    assert fog.controller.arch == "muscle8_reflex" and fog.duration_s == 12.0
    assert [list(p) for p in fog.mlr.schedules["theta_mlr"]] == [[0.0, 0.0], [3.0, 5.0], [7.0, 0.0]]
    assert fog.harness.enabled and tuple(fog.harness.window_s) == (3.0, 7.0)     # only while frozen
    over = load_config("human_fog", base="human_walk")
    assert over.controller.arch == "reflex_gait" and over.name == "human_fog"
    assert over.mlr.schedules["theta_mlr"] == fog.mlr.schedules["theta_mlr"]
    init = load_config("human_init")
    assert init.sim.init_pose == "stand" and init.sim.init_speed == 0.0 and not init.harness.enabled


def test_experiment_configs_use_their_gaits_parameters():
    """human_fog / human_init / human_parkinson ship no file of their own: simulate uses the
    gait's (the nearest ancestor with one); a config with its own file keeps it."""
    from mjxgait.scenario.config import config_lineage
    from mjxgait.scenario.experiment import build_experiment
    assert config_lineage("human_fog") == ["human_fog", "human_walk_cpg", "human_walk"]
    for name in ("human_fog", "human_init", "human_parkinson"):
        assert build_experiment(load_config(name)).shipped_params_path().name == "human_walk_cpg.json"
    assert build_experiment(load_config("human_walk_cpg")).shipped_params_path().name == "human_walk_cpg.json"
    assert not build_experiment(load_config("joint6_speed")).shipped_params_path().is_file()


def test_report_writes_the_tables_and_figures_of_a_thesis_json(tmp_path):
    """write_thesis on the shipped run's thesis.json: every file it names exists, and the
    markdown carries each experiment's row and every dose."""
    from mjxgait.output.thesis_report import write_thesis
    doc = json.loads((REPO / "docs" / "results" / "thesis" / "thesis.json").read_text())
    files = write_thesis(doc, tmp_path)
    assert {p.name for p in files} == {"thesis.json", "thesis.md", "fog_speed.png", "init_speed.png",
                                       "dose_response.png"}
    assert all(p.stat().st_size > 0 for p in files)
    md = (tmp_path / "thesis.md").read_text()
    for key in ("balance (§5.5)", "freezing (§5.3.3)", "initiation (§5.4)", "parkinsonian gait"):
        assert key in md
    rows = doc["experiments"]["parkinson"]["rows"]
    assert md.count("| theta_mlr |") + md.count("| alpha_mlr |") + md.count("| sens_sens |") >= len(rows)


def test_figure_titles_say_what_the_run_did():
    """A freeze command on a gait that kept walking is titled with its speeds, not as a
    freeze; a fall says when."""
    from mjxgait.output.thesis_report import experiment_title
    walk = {"fell": False, "fall_time_s": None, "speed_before_m_s": 1.1, "speed_frozen_m_s": 0.95}
    t = experiment_title("fog", walk, "human_walk_cpg")
    assert t == "freeze command (θ_MLR = 5) on human_walk_cpg: speed 1.10 m/s before, 0.95 m/s while commanded"
    assert "freezing" not in t
    assert experiment_title("init", {"fell": True, "fall_time_s": 0.93}, "g").endswith("fell at 0.93 s")
    assert experiment_title("init", {"fell": False, "fall_time_s": None, "speed_steady_m_s": None}, "g") == \
        "CPG release from standing on g: steady speed n/a"
