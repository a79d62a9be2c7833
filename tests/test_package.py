"""Importing the package has no side effects and stays light (issue 14)."""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_import_sets_nothing_and_loads_no_optimizer():
    code = ("import os, sys; before = dict(os.environ); import mjxgait, mjxgait.analysis.gait; "
            "changed = sorted(k for k in set(os.environ) | set(before) if os.environ.get(k) != before.get(k)); "
            "print(changed); print(sorted(m for m in ('evosax', 'flax', 'optax', 'matplotlib', 'tqdm') if m in sys.modules)); "
            "print(mjxgait.analysis.gait.__name__, mjxgait.load_model.__module__)")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "MPLBACKEND")}
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    changed, loaded, names = r.stdout.strip().splitlines()
    assert changed == "[]" and loaded == "[]", r.stdout
    assert names == "mjxgait.analysis.gait mjxgait.body.model"
    assert "warp" not in r.stdout                 # MJX's import message stays off stdout


def test_no_compile_cache_in_the_repository():
    r = subprocess.run(["git", "ls-files", ".jax_cache*"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0 or r.stdout.strip() == ""


def test_version_matches_pyproject():
    import tomllib

    from mjxgait import __version__
    assert tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"] == __version__
