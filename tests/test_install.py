"""A built wheel carries its models, sweep configs and shipped parameters: installed (not
editable) into a fresh folder and run from another folder, ``simulate default`` works and
reads everything from the installed package (issue 14)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_installs_and_runs_from_anywhere(tmp_path):
    pytest.importorskip("hatchling", reason="hatchling (the build backend, in the test extra) is missing")
    wheels, site, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(REPO)],
                   check=True, cwd=work, capture_output=True)
    (whl,) = wheels.glob("mjxgait-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(whl)], check=True,
                   cwd=work, capture_output=True)
    assert (site / "mjxgait" / "_assets" / "models" / "gait2d.xml").is_file()
    assert (site / "mjxgait" / "_assets" / "sweeps" / "params" / "human_walk.json").is_file()
    # the installed copy only (an editable install of the repo may be on sys.path as well:
    # PYTHONPATH comes first); the current environment's dependencies
    env = dict(os.environ, PYTHONPATH=str(site), JAX_PLATFORMS="cpu")
    py = lambda *a, **k: subprocess.run([sys.executable, *a], cwd=work, env=env, capture_output=True,  # noqa: E731
                                        text=True, timeout=300, **k)
    r = py("-c", "import mjxgait, mjxgait.core.resources as r; print(mjxgait.__file__); print(r.models_dir())")
    assert r.returncode == 0, r.stderr
    assert all(line.startswith(str(site)) for line in r.stdout.split()), r.stdout
    out = tmp_path / "run"
    # balance: a config with a shipped file, so the parameters come from the installed assets
    r = py("-m", "mjxgait.simulate", "balance", "--set", "duration_s=0.3", "--set", "objective.skip_s=0.1",
           "--set", "output.video=false", "--format", "opensim", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["params_source"].startswith(str(site)) and s["params_source"].endswith("balance.json")
    assert s["duration_s"] == pytest.approx(0.3) and s["model"] == "gait2d_walk"
    assert s["code_version"] == "0.1.0"                 # no git checkout around the installed copy
    assert (out / "joint_angles.png").stat().st_size > 1000
    assert "compiling" in r.stderr and "distance" in r.stdout
    assert (out / "kinematics.mot").is_file() and (out / "grf.xml").is_file()    # --format opensim
    r = py("-m", "mjxgait.export", str(out), "--out", str(tmp_path / "os"))
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "os" / "kinematics.mot").read_text() == (out / "kinematics.mot").read_text()
    for cli in ("sweep", "bench"):
        assert py("-m", f"mjxgait.{cli}", "--help").returncode == 0
