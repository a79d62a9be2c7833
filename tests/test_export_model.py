"""``export`` uses the model the run recorded (summary.json ``model``): gait2d and
gait2d_walk have the same joints but different contact points, so exporting a gait2d_walk run
with gait2d moves the centre of pressure in grf.mot. An explicit other model is used with one
``warning:`` line; a run that records none is exported with gait2d, as before, saying so.
No simulation: synthetic run folders (opensim not needed)."""
import json
from pathlib import Path

import numpy as np
import pytest

from mjxgait.cli import export
from mjxgait.core.resources import model_path, model_record
from mjxgait.core.types import MUSCLE_NAMES
from mjxgait.output.export import export_run


def _run(folder: Path, summary: dict | None) -> Path:
    """A run folder standing still on gait2d's start pose, more load on the heels than on the
    toes (so the centre of pressure depends on where the model puts them)."""
    import mujoco
    m = mujoco.MjModel.from_xml_path(str(model_path("gait2d")))
    T = 5
    folder.mkdir(parents=True)
    np.savez(folder / "trajectory.npz", t=0.01 * np.arange(1, T + 1), qpos=np.tile(m.qpos0, (T, 1)),
             grf_heel=np.full((T, 2), 0.5), grf_toe=np.full((T, 2), 0.2),
             excitation=np.zeros((T, 18)), activation=np.zeros((T, 18)), muscle_names=np.array(MUSCLE_NAMES))
    if summary is not None:
        (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def _grf(folder: Path) -> np.ndarray:
    return np.loadtxt(folder / "grf.mot", skiprows=7)


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    """grf.mot exported with each model named explicitly, from a run that records none."""
    base = _run(tmp_path_factory.mktemp("truth") / "run", None)
    out = {}
    for name in ("gait2d", "gait2d_walk"):
        export_run(base, base.parent / name, model=name)
        out[name] = _grf(base.parent / name)
    assert np.abs(out["gait2d"] - out["gait2d_walk"]).max() > 1e-3       # the models' feet differ
    return out


def test_export_defaults_to_the_recorded_model(tmp_path, truth, capsys):
    run = _run(tmp_path / "run", {"config": "human_walk", "model": "gait2d_walk"})
    assert export.main([str(run)]) == 0
    cap = capsys.readouterr()
    np.testing.assert_array_equal(_grf(run), truth["gait2d_walk"])
    assert "warning" not in cap.err
    # the same model named as its file is the same model: no warning
    assert export.main([str(run), "--force", "--model", str(model_path("gait2d_walk"))]) == 0
    assert "warning" not in capsys.readouterr().err


def test_another_model_is_used_with_one_warning_line(tmp_path, truth, capsys):
    run = _run(tmp_path / "run", {"config": "human_walk", "model": "gait2d_walk"})
    assert export.main([str(run), "--model", "gait2d"]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and err[0].startswith("warning: "), err
    assert "gait2d_walk" in err[0] and "centre of pressure" in err[0]
    np.testing.assert_array_equal(_grf(run), truth["gait2d"])


def test_an_old_run_without_the_key_is_exported_with_gait2d_saying_so(tmp_path, truth, capsys):
    run = _run(tmp_path / "old", {"config": "human_walk", "distance_m": 1.0})      # no "model"
    assert export.main([str(run)]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and err[0].startswith("warning: ") and "assuming gait2d" in err[0], err
    assert "gait2d_walk" in err[0]            # its config now runs gait2d_walk: the hint names it
    np.testing.assert_array_equal(_grf(run), truth["gait2d"])
    bare = _run(tmp_path / "bare", None)                                           # no summary.json
    assert export.main([str(bare), "--model", "gait2d_walk"]) == 0                 # given: used, silently
    assert "warning" not in capsys.readouterr().err
    np.testing.assert_array_equal(_grf(bare), truth["gait2d_walk"])


def test_an_unreadable_summary_is_one_error_line(tmp_path, capsys):
    run = _run(tmp_path / "run", None)
    (run / "summary.json").write_text("{not json")
    assert export.main([str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "summary.json" in err and len(err.strip().splitlines()) == 1


def test_model_record_keeps_names_and_makes_paths_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert model_record("gait2d_walk") == "gait2d_walk"
    assert model_record("mine/walk.xml") == str(tmp_path / "mine" / "walk.xml")
