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


PKG = REPO / "mjxgait"
MAX_LINES = 400


def all_modules() -> list[str]:
    """Every module of the package, found on disk (``mjxgait.x.y``; packages by name)."""
    out = []
    for f in sorted(PKG.rglob("*.py")):
        parts = f.relative_to(REPO).with_suffix("").parts
        out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def test_importing_any_module_changes_no_environment():
    """Every module of mjxgait, imported one after the other in one process: os.environ is
    the same after each import (the environment is set only by the CLIs' setup_jax_env)."""
    mods = all_modules()
    assert len(mods) > 50 and "mjxgait.output.render" in mods
    code = ("import importlib, os, sys, json; bad = {}\n"
            f"for name in {mods!r}:\n"
            "    before = dict(os.environ); importlib.import_module(name)\n"
            "    diff = sorted(k for k in set(os.environ) | set(before) if os.environ.get(k) != before.get(k))\n"
            "    if diff: bad[name] = diff\n"
            "print(json.dumps(bad))")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "MPLBACKEND")}
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().splitlines()[-1] == "{}", f"modules that change os.environ at import: {r.stdout}"


def test_no_module_exceeds_the_line_limit():
    long = {str(f.relative_to(REPO)): n for f in sorted(PKG.rglob("*.py"))
            if (n := len(f.read_text().splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_compile_cache_in_the_repository():
    r = subprocess.run(["git", "ls-files", ".jax_cache*"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0 or r.stdout.strip() == ""


def test_version_matches_pyproject():
    import tomllib

    from mjxgait import __version__
    assert tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"] == __version__
