"""The Python API compiles through the commands' persistent compilation cache
(:func:`mjxgait.cli.common.use_compile_cache`): by default it points jax at
``~/.cache/mjxgait/jax``, a folder or flag the user set wins, ``cache=False`` changes
nothing, and ``run_simulation`` in a new process loads the rollout that ``simulate`` compiled
and stored there (from a copy in the user's own folder too). Every case runs in a fresh process with its own HOME (the suite's conftest sets a cache
folder of its own)."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"


def _py(code: str, home: Path, env_extra: dict | None = None, drop=("JAX_COMPILATION_CACHE_DIR",),
        timeout: int = 300) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter with HOME=``home`` and without the variables
    ``drop``; the last stdout line is expected to be JSON."""
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(HOME=str(home), **(env_extra or {}))
    home.mkdir(parents=True, exist_ok=True)
    r = subprocess.run([sys.executable, "-c", code], cwd=home, env=env, capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


def _last_json(r) -> dict:
    return json.loads(r.stdout.strip().splitlines()[-1])


# A run_simulation that stops at its parameter file (after the cache is set up and the model
# built, before any compile), then reports the process's cache settings.
_STOP_EARLY = """
import json, os, sys
{pre}
import mjxgait
try:
    mjxgait.run_simulation("default", params="no-such-file.json", progress=False, {cache})
except Exception as e:
    assert "no-such-file.json" in str(e), e
import jax
print(json.dumps({{"env": os.environ.get("JAX_COMPILATION_CACHE_DIR"), "jax": jax.config.jax_compilation_cache_dir,
                   "xla_flags": os.environ.get("XLA_FLAGS", "")}}))
"""


def _stop_early(home, pre="", cache="cache=True", **kw):
    return _last_json(_py(_STOP_EARLY.format(pre=pre, cache=cache), home, **kw))


def test_the_api_uses_the_commands_cache_folder_by_default(tmp_path):
    got = _stop_early(tmp_path / "home", drop=("JAX_COMPILATION_CACHE_DIR", "XLA_FLAGS"))
    want = str(tmp_path / "home" / ".cache" / "mjxgait" / "jax")
    assert got["env"] == got["jax"] == want
    assert f"{FLAG}=false" in got["xla_flags"].split()          # the commands' flag: their programs' key


def test_cache_false_changes_no_process_setting(tmp_path):
    got = _stop_early(tmp_path / "home", cache="cache=False", drop=("JAX_COMPILATION_CACHE_DIR", "XLA_FLAGS"))
    assert got == {"env": None, "jax": None, "xla_flags": ""}
    assert not (tmp_path / "home" / ".cache" / "mjxgait" / "jax").exists()


def test_a_folder_or_flag_the_user_set_wins(tmp_path):
    mine = str(tmp_path / "mine")
    # in the environment, before jax is imported
    got = _stop_early(tmp_path / "a", env_extra={"JAX_COMPILATION_CACHE_DIR": mine,
                                                 "XLA_FLAGS": f"{FLAG}=true"})
    assert got["env"] == got["jax"] == mine and got["xla_flags"] == f"{FLAG}=true"
    # through jax.config, after jax is imported (a notebook)
    got = _stop_early(tmp_path / "b", pre=f"import jax; jax.config.update('jax_compilation_cache_dir', {mine!r})")
    assert got["jax"] == mine and got["env"] is None
    # a cache the user turned off stays off
    got = _stop_early(tmp_path / "c", env_extra={"JAX_ENABLE_COMPILATION_CACHE": "false"})
    assert got["env"] is None and got["jax"] is None
    for h in "abc":
        assert not (tmp_path / h / ".cache" / "mjxgait" / "jax").exists()


# A real run: the default config on the gait2d_walk model for 0.3 s, no run folder.
_RUN = """
import json, os
{pre}
import mjxgait
r = mjxgait.run_simulation("default", None, duration_s=0.3, objective__skip_s=0.1, model="gait2d_walk",
                           figures=False, video=False)
import jax
print(json.dumps({{"jax": jax.config.jax_compilation_cache_dir, "model": r.summary["model"]}}))
"""


@pytest.mark.slow      # one rollout compile (about a minute on 2 cores), then loads from the cache
def test_the_api_loads_what_the_command_stored_and_a_users_folder_wins(tmp_path):
    home = tmp_path / "home"
    default = home / ".cache" / "mjxgait" / "jax"
    out = tmp_path / "run"
    # the command compiles the rollout and stores it in its cache (~/.cache/mjxgait/jax)
    r = _py(f"""
import sys
from mjxgait.cli import simulate
sys.exit(simulate.main(["default", "--set", "duration_s=0.3", "--set", "objective.skip_s=0.1",
                        "--set", "model=gait2d_walk", "--no-video", "--no-figures", "--out", {str(out)!r}]))
""", home, timeout=900)
    assert "stored it in the program cache" in r.stderr, r.stderr[-2000:]
    assert len(list(default.glob("mjxgait-program-*.pkl"))) == 1
    assert json.loads((out / "summary.json").read_text())["model"] == "gait2d_walk"     # what export reads

    # the API in a new process, nothing set up by the caller: the same folder, the program loads
    r = _py(_RUN.format(pre=""), home, timeout=900)
    assert _last_json(r) == {"jax": str(default), "model": "gait2d_walk"}
    assert "from the program cache" in r.stderr and "compiling" not in r.stderr, r.stderr[-2000:]

    # a user's folder (set through jax.config, jax imported first) wins: it holds a copy of
    # the cache, the program loads from there and nothing goes to the default folder
    mine = tmp_path / "mine"
    shutil.copytree(default, mine)
    home2 = tmp_path / "home2"
    r = _py(_RUN.format(pre=f"import jax; jax.config.update('jax_compilation_cache_dir', {str(mine)!r})"),
            home2, timeout=900)
    assert _last_json(r)["jax"] == str(mine)
    assert "from the program cache" in r.stderr and "compiling" not in r.stderr, r.stderr[-2000:]
    assert not (home2 / ".cache" / "mjxgait" / "jax").exists()
