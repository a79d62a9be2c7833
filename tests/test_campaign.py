"""scripts/research/gpu/campaign.sh (issue 26) and mjxgait.benchmarks.time_to_gait.

CI: the time-to-gait bookkeeping (pure functions) and the campaign's plumbing (every part
with a stub interpreter: files, the step record, a failed and a timed-out step that do not
stop the part; part 2 only points to scripts/research/gpu/portfolio.sh). ``full_check``: the
real ``--dry-run`` of parts 1 and 3 on the CPU (tiny sizes, but every compile is real:
minutes each), checking the files and their JSON keys.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mjxgait.benchmarks import time_to_gait_summary as ttg

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "research" / "gpu" / "campaign.sh"

#: the files each part writes (besides nothing else), and its steps in order
PART_FILES = {
    1: {"part1.log", "campaign_1.json", "bench_human_walk.json", "stages_human_walk.json",
        "guard_human_walk_1ms.json", "guard_human_walk_2ms.json", "bench_default.json"},
    2: {"part2.log", "campaign_2.json"},
    3: {"part3.log", "campaign_3.json", "gradient_cpg.json", "gradient_single_joint.json",
        "gradient_table.md"},
}
PART_STEPS = {1: ["bench_human_walk", "guard_1ms", "guard_2ms", "bench_default", "stages_human_walk"],
              2: ["time_to_gait"], 3: ["grad_cpg", "grad_sj", "table"]}
#: the status of every step of a part that runs through (part 2 has moved to portfolio.sh)
PART_STATUS = {1: "ok", 2: "moved", 3: "ok"}
SUMMARY_KEYS = {"part", "dry_run", "budget_s", "started", "wall_s", "host", "gpu", "python", "commit",
                "settings", "steps", "files"}
STEP_KEYS = {"name", "status", "rc", "seconds", "timeout_s", "note", "outputs"}

STUB = '''\
#!{python}
"""Stand-in interpreter: writes {{"stub": argv}} wherever --json/--out/--md point, prints a
line for gradient_table.py; exits 3 if STUB_FAIL is in its argv, sleeps if one of the
comma-separated STUB_SLEEP is."""
import json, os, sys, time
argv = sys.argv[1:]
line = " ".join(argv)
if os.environ.get("STUB_FAIL") and os.environ["STUB_FAIL"] in line:
    print("stub: failing on purpose", file=sys.stderr)
    sys.exit(3)
if any(w and w in line for w in os.environ.get("STUB_SLEEP", "").split(",")):
    time.sleep(60)
for flag in ("--json", "--out", "--md"):
    if flag in argv:
        with open(argv[argv.index(flag) + 1], "w") as fh:
            json.dump({{"stub": argv}}, fh)
if argv and argv[0].endswith("gradient_table.py"):
    print("| stub table |", argv[1:])
print("stub ran:", line)
'''


def _env(extra: dict) -> dict:
    """The environment without the campaign's own settings (a developer's ONLY=... must not
    change what the tests see), plus ``extra``."""
    own = ("ONLY", "P2_", "P3_", "STUDY_ARGS", "CAMPAIGN_", "GPU_SETUP", "STUB_")
    return {**{k: v for k, v in os.environ.items() if not k.startswith(own)}, **extra}


def _run(part: int, out: Path, env_extra: dict, timeout: float = 600) -> subprocess.CompletedProcess:
    env = _env(env_extra)
    return subprocess.run(["bash", str(SCRIPT), str(part), str(out), "--dry-run"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _summary(out: Path, part: int) -> dict:
    s = json.loads((out / f"campaign_{part}.json").read_text())
    assert SUMMARY_KEYS <= set(s), set(s)
    for st in s["steps"]:
        assert STEP_KEYS <= set(st), st
    return s


@pytest.fixture
def stub(tmp_path) -> Path:
    p = tmp_path / "stub_python"
    p.write_text(STUB.format(python=sys.executable))
    p.chmod(0o755)
    return p


# -- time-to-gait bookkeeping -----------------------------------------------------------------
def test_core_bands_are_twenty():
    names = ttg.core_band_names()
    assert len(names) == ttg.N_CORE == 20 and names[-1] == "no_fall" and len(set(names)) == 20
    assert "cost_of_transport" not in names and "speed" in names


def test_count_core_bands():
    names = ttg.core_band_names()
    acc = {k: {"pass": i % 2 == 0} for i, k in enumerate(names)}
    acc["cost_of_transport"] = {"pass": True}           # not a core band: not counted
    acc["all_pass"] = False
    del acc[names[0]]                                    # a missing band fails
    c = ttg.count_core_bands(acc)
    assert c["n"] == 9 and names[0] in c["failed"] and names[2] in c["passed"]
    assert sorted(c["passed"] + c["failed"]) == sorted(names)


def test_time_to_k():
    checks = [{"generation": 1, "wall_s": 10.0, "bands": 3}, {"generation": 2, "wall_s": 12.0, "bands": None},
              {"generation": 4, "wall_s": 20.0, "bands": 7}, {"generation": 6, "wall_s": 30.0, "bands": 5}]
    t = ttg.time_to_k(checks)
    assert set(t) == {str(k) for k in range(21)}
    assert t["3"] == {"generation": 1, "wall_s": 10.0}
    assert t["4"] == {"generation": 4, "wall_s": 20.0} == t["7"]
    assert t["8"] is None


def _run_rec(method, seed, reached, wall, gen, best):
    checks = [{"generation": 1, "wall_s": 5.0, "bands": 2}, {"generation": gen, "wall_s": wall, "bands": best}]
    return {"method": method, "seed": seed, "reached": reached, "wall_s_to_gait": wall if reached else None,
            "generation_to_gait": gen if reached else None, "best_bands": best, "wall_s": wall,
            "generation_s_median": 1.0, "checks": checks, "time_to_k": ttg.time_to_k(checks)}


def test_summarise_speedup_and_common_k():
    runs = [_run_rec("mf", 0, True, 20.0, 4, 16), _run_rec("mf", 1, True, 40.0, 8, 15),
            _run_rec("cma", 0, True, 90.0, 6, 15), _run_rec("cma", 1, True, 150.0, 9, 17)]
    s = ttg.summarise(runs, 15)
    assert s["methods"]["mf"]["reached"] == 2 and s["methods"]["mf"]["wall_s_to_gait_median"] == 30.0
    assert s["methods"]["cma"]["wall_s_to_gait_median"] == 120.0
    assert s["mf_speedup"] == pytest.approx(4.0)
    assert s["common_k"] == 15
    assert s["mf_speedup_common_k"] == pytest.approx(4.0)
    # one plain run misses the gait: no speed-up to the gait, but one at the common k
    runs[3] = _run_rec("cma", 1, False, 200.0, 12, 9)
    s = ttg.summarise(runs, 15)
    assert s["mf_speedup"] is None and s["methods"]["cma"]["wall_s_to_gait_median"] is None
    assert s["common_k"] == 9
    assert s["methods"]["cma"]["wall_s_to_common_k_median"] == pytest.approx((90.0 + 200.0) / 2)
    md = ttg.markdown({"info": {"config": "human_walk"}, "runs": runs + [{"method": "mf", "seed": 2,
                                                                           "error": "boom"}], "summary": s})
    assert md.count("\n| mf |") == 3 and "failed: boom" in md and "common k" in md


def test_clean_json():
    import numpy as np
    x = ttg.clean_json({"a": np.float32(1.5), "b": float("nan"), "c": [np.int64(2), np.bool_(True)], 3: None})
    assert x == {"a": 1.5, "b": None, "c": [2, True], "3": None}
    json.dumps(x, allow_nan=False)


# -- the campaign's plumbing (stub interpreter) -----------------------------------------------
@pytest.mark.parametrize("part", [1, 2, 3])
def test_campaign_plumbing(part, stub, tmp_path):
    out = tmp_path / f"out{part}"
    r = _run(part, out, {"CAMPAIGN_PYTHON": str(stub)}, timeout=120)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    files = {p.name for p in out.iterdir()}
    assert files == PART_FILES[part], files
    assert len(files) <= 8 and all(p.is_file() for p in out.iterdir())
    s = _summary(out, part)
    assert s["part"] == part and s["dry_run"] is True
    assert [st["name"] for st in s["steps"]] == PART_STEPS[part]
    assert all(st["status"] == PART_STATUS[part] and st["rc"] == 0 for st in s["steps"]), s["steps"]
    assert set(s["files"]) == files
    for name in files - {f"part{part}.log", "gradient_table.md"}:
        json.loads((out / name).read_text())               # every JSON parses


def test_campaign_keeps_going(stub, tmp_path):
    """A failing step and a step stopped at its timeout are recorded; the others still run."""
    out = tmp_path / "out"
    r = _run(1, out, {"CAMPAIGN_PYTHON": str(stub), "STUB_FAIL": "guard_human_walk_1ms",
                      "STUB_SLEEP": "stages_human_walk,guard_human_walk_2ms", "CAMPAIGN_STEP_TIMEOUT_S": "3"},
             timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    st = {x["name"]: x for x in _summary(out, 1)["steps"]}
    assert [x for x in st] == PART_STEPS[1]
    for name in ("stages_human_walk", "guard_2ms"):          # in the foreground / in the background
        assert st[name]["status"] == "timeout" and st[name]["rc"] == 124 and st[name]["timeout_s"] == 3, st[name]
    assert st["guard_1ms"]["status"] == "failed" and st["guard_1ms"]["rc"] == 3
    assert "no guard_human_walk_1ms.json" in st["guard_1ms"]["note"]
    for name in ("bench_human_walk", "bench_default"):
        assert st[name]["status"] == "ok", st[name]
    assert not (out / "guard_human_walk_1ms.json").exists() and (out / "bench_default.json").is_file()
    log = (out / "part1.log").read_text()
    assert "=== [guard_1ms] output" in log and "stub: failing on purpose" in log


def test_campaign_only_and_usage(stub, tmp_path):
    out = tmp_path / "out"
    r = _run(1, out, {"CAMPAIGN_PYTHON": str(stub), "ONLY": "guard_2ms"}, timeout=120)
    assert r.returncode == 0
    st = {x["name"]: x["status"] for x in _summary(out, 1)["steps"]}
    assert st.pop("guard_2ms") == "ok" and set(st.values()) == {"skipped"}
    assert {p.name for p in out.iterdir()} == {"part1.log", "campaign_1.json", "guard_human_walk_2ms.json"}
    bad = subprocess.run(["bash", str(SCRIPT), "4", str(out)], cwd=REPO, capture_output=True, text=True)
    assert bad.returncode == 2 and "usage" in bad.stderr


# -- the real dry runs (every compile real: minutes on a 2-core CPU) --------------------------
def _dry(part: int, tmp_path) -> tuple[Path, dict]:
    out = tmp_path / f"dry{part}"
    env = {"CAMPAIGN_PYTHON": sys.executable}
    r = _run(part, out, env, timeout=3600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    files = {p.name for p in out.iterdir()}
    assert files == PART_FILES[part] and len(files) <= 8, files
    s = _summary(out, part)
    bad = [st for st in s["steps"] if st["status"] != "ok"]
    assert not bad, textwrap.shorten(str(bad), 2000) + (out / f"part{part}.log").read_text()[-3000:]
    return out, s


@pytest.mark.full_check
def test_dry_run_part1(tmp_path):
    out, _ = _dry(1, tmp_path)
    for name in ("bench_human_walk.json", "bench_default.json"):
        b = json.loads((out / name).read_text())
        assert {"info", "mjx", "mujoco_c", "c_closed_loop", "ratio_best_mjx_over_c",
                "ratio_best_mjx_over_c_closed"} <= set(b), name
        assert [r["batch"] for r in b["mjx"]] == [4] and b["mjx"][0]["sim_s_per_s"] > 0
        assert b["c_closed_loop"]["finite"] is True
    assert json.loads((out / "bench_human_walk.json").read_text())["info"]["arch"] == "reflex_gait"
    st = json.loads((out / "stages_human_walk.json").read_text())["profile_stages"]
    assert {"rows", "constraint_pipeline_share"} <= set(st)
    names = {r["name"] for r in st["rows"]}
    assert {"mjx.step", "solver", "collision"} <= names
    for ms, ts in (("1ms", 0.001), ("2ms", 0.002)):
        g = json.loads((out / f"guard_human_walk_{ms}.json").read_text())["accuracy_guard"]
        assert g["fast_timestep"] == pytest.approx(ts) and g["n"] == 4 and isinstance(g["pass"], bool)


def test_part2_points_to_portfolio(tmp_path):
    """Part 2 moved to scripts/research/gpu/portfolio.sh: a pointer, no setup, exit 0."""
    for dry in (True, False):
        out = tmp_path / f"out{int(dry)}"
        env = _env({"GPU_SETUP": "gpu", "CAMPAIGN_PYTHON": "/nonexistent/python"})
        r = subprocess.run(["bash", str(SCRIPT), "2", str(out)] + (["--dry-run"] if dry else []), cwd=REPO,
                           env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr[-2000:]
        assert "scripts/research/gpu/portfolio.sh" in r.stdout
        assert {p.name for p in out.iterdir()} == PART_FILES[2]
        s = _summary(out, 2)
        assert s["dry_run"] is dry and [(st["name"], st["status"]) for st in s["steps"]] == [("time_to_gait", "moved")]
        assert "portfolio.sh" in s["steps"][0]["note"]
        assert "setup" not in (out / "part2.log").read_text()


@pytest.mark.full_check
def test_dry_run_part3(tmp_path):
    out, _ = _dry(3, tmp_path)
    for name, cell in (("gradient_cpg.json", "human_walk@1s+soft+ms->1.5s"),
                       ("gradient_single_joint.json", "single_joint@0.5s")):
        g = json.loads((out / name).read_text())
        assert [c["name"] for c in g["cells"]] == [cell]
        assert "error" not in g["cells"][0] and "estimators" in g["cells"][0]
    assert (out / "gradient_table.md").read_text().count("| cell |") == 2


@pytest.mark.parametrize("part,expect", [
    (1, ["--config human_walk --batch 4096,16384 --steps 1000 --reps 1 --c-batch 4096 --c-closed-batch 1024 "
         "--c-closed-duration 0.2 --json",
         "--profile-stages --batch 16384 --stage-batch 16384 --stage-steps 300",
         "--guard 64 --guard-duration 2.0 --json", "--set sim.timestep=0.002 --set sim.control_dt=0.002",
         "-m mjxgait.bench --batch 16384 --steps 1000 --reps 1 --c-batch 4096 --c-closed-batch 1024",
         "=== [bench_human_walk] (timeout 155 s)", "=== [bench_default] (timeout 110 s)",
         "=== [guard_1ms] in the background (timeout 130 s)"]),
    (2, ["scripts/research/gpu/portfolio.sh"]),
    (3, ["--seeds 10 --K 8 --steps 4 --ref-pairs 200 --cells human_walk_cpg@1s,human_walk_cpg@2s,human_walk_cpg@5s",
         "--seeds 10 --K 8 --steps 4 --ref-pairs 200 --cells single_joint@2s"]),
])
def test_campaign_device_command_lines(part, expect, stub, tmp_path):
    """Without --dry-run (the wheel install skipped): the device sizes reach the commands."""
    out = tmp_path / "out"
    env = _env({"CAMPAIGN_PYTHON": str(stub), "GPU_SETUP": "none"})
    r = subprocess.run(["bash", str(SCRIPT), str(part), str(out)], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    log = (out / f"part{part}.log").read_text()
    for e in expect:
        assert e in log, e
    s = _summary(out, part)
    assert s["dry_run"] is False and s["budget_s"] == 540
    assert all(st["status"] == PART_STATUS[part] for st in s["steps"])
    assert {p.name for p in out.iterdir()} == PART_FILES[part]


def test_stages_skipped_without_its_time(stub, tmp_path):
    """The stage profile (~300 s) starts only with 240 s left: a short part 1 records it as
    skipped, with the ONLY= rerun in its note, and runs the other steps."""
    out = tmp_path / "out"
    env = _env({"CAMPAIGN_PYTHON": str(stub), "GPU_SETUP": "none", "CAMPAIGN_BUDGET_S": "200"})
    r = subprocess.run(["bash", str(SCRIPT), "1", str(out)], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    st = {x["name"]: x for x in _summary(out, 1)["steps"]}
    assert list(st) == PART_STEPS[1]
    assert st["stages_human_walk"]["status"] == "skipped"
    assert "needs 240 s" in st["stages_human_walk"]["note"] and "ONLY=stages_human_walk" in st["stages_human_walk"]["note"]
    assert all(st[n]["status"] == "ok" for n in PART_STEPS[1][:-1]), st
    assert not (out / "stages_human_walk.json").exists()
