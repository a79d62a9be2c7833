"""What a person sees from the CLIs, without compiling a rollout: errors before the heavy
imports, nearest config names and --list, no folder left by a failed run, export refusing to
overwrite, help text without markup and with a line per option, progress off a terminal,
the Ctrl-C line, the verdict and band names of summary.json, and the program cache."""
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjxgait.cli import bench, export, portfolio, sensitivity, simulate, sweep, thesis
from mjxgait.cli.common import run_main
from mjxgait.cli.console import LineStream

CLIS = {"simulate": simulate, "sweep": sweep, "export": export, "thesis": thesis, "bench": bench,
        "sensitivity": sensitivity, "portfolio": portfolio}
MARKUP = ("``", ":func:", ":mod:", ":class:", ":meth:", ":data:")


def test_bad_input_fails_before_jax_and_mujoco_are_imported(tmp_path):
    """In a fresh process: each bad input is one error line and neither jax nor mujoco was
    imported to find it."""
    code = f"""
import sys
from mjxgait.cli import simulate, sweep
cases = [simulate.main(["human_wlk"]), simulate.main(["default", "--set", "sim.bogus=1"]),
         simulate.main(["default", "--params", {str(tmp_path / "none.json")!r}]),
         sweep.main(["--set", "optimizer.populaton=8"]), simulate.main(["--list"])]
print(cases, [m for m in ("jax", "mujoco") if m in sys.modules])
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[2, 2, 2, 2, 0] []", r.stdout
    errors = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(errors) == 4 and all(x.startswith("error: ") for x in errors), r.stderr
    assert not (tmp_path / "runs").exists()


def test_unknown_config_names_the_nearest_and_list_lists_all(capsys):
    assert simulate.main(["human_wlk"]) == 2
    err = capsys.readouterr().err
    assert "config not found: human_wlk" in err and "did you mean human_walk" in err and "--list" in err
    from mjxgait.scenario.config import config_names
    for cli in (simulate, sweep, sensitivity):
        assert cli.main(["--list"]) == 0
        out = capsys.readouterr().out
        listed = [line.split()[0] for line in out.splitlines()[2:]]
        assert listed == config_names() and "human_walk" in listed
    with pytest.raises(SystemExit):                  # simulate needs CONFIG unless --list
        simulate.main([])
    assert "required: config" in capsys.readouterr().err


def test_config_validation_reads_the_registry_names_without_importing_it():
    from mjxgait.scenario import config
    from mjxgait.spinal.registry import ARCH_NAMES
    assert config.ARCH_NAMES == ARCH_NAMES


def test_cli_copies_match_their_sources():
    """Names the CLIs keep so that --help and the checks need no heavy import."""
    from mjxgait.benchmarks import kernels
    assert bench.DEFAULT_SET == kernels.DEFAULT_SET


def test_failed_runs_leave_no_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert simulate.main(["default", "--params", "none.json"]) == 2          # default --out: runs/...
    assert simulate.main(["default", "--params", "none.json", "--out", "o"]) == 2
    (tmp_path / "bad.json").write_text("{not json")
    assert simulate.main(["default", "--params", "bad.json", "--out", "o"]) == 2
    assert "not readable JSON" in capsys.readouterr().err
    # a check once jax is loaded: the population does not split over 3 devices
    assert sweep.main(["--out", "s", "--set", "optimizer.devices=3"]) == 2
    assert "optimizer.devices" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def _fake_run(folder: Path) -> Path:
    """A gait2d run folder with a trajectory.npz that export can read (standing still)."""
    import mujoco
    from mjxgait.core.resources import models_dir
    from mjxgait.core.types import MUSCLE_NAMES
    m = mujoco.MjModel.from_xml_path(str(models_dir() / "gait2d.xml"))
    T = 5
    folder.mkdir()
    np.savez(folder / "trajectory.npz", t=0.01 * np.arange(1, T + 1), qpos=np.tile(m.qpos0, (T, 1)),
             grf_heel=np.full((T, 2), 0.5), grf_toe=np.full((T, 2), 0.5),
             excitation=np.zeros((T, 18)), activation=np.zeros((T, 18)), muscle_names=np.array(MUSCLE_NAMES))
    return folder


def test_export_refuses_to_overwrite_without_force(tmp_path, capsys):
    run = _fake_run(tmp_path / "run")
    assert export.main([str(run)]) == 0
    written = sorted(Path(x).name for x in capsys.readouterr().out.split())
    assert written == sorted(export.EXPORT_FILES)
    (run / "kinematics.mot").write_text("mine")
    assert export.main([str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "kinematics.mot" in err and "--force" in err
    assert (run / "kinematics.mot").read_text() == "mine"
    assert export.main([str(run), "--force"]) == 0
    assert (run / "kinematics.mot").read_text() != "mine"
    assert export.main([str(run), "--out", str(tmp_path / "elsewhere")]) == 0     # a new folder is fine


@pytest.mark.parametrize("name", sorted(CLIS))
def test_help_is_plain_and_every_option_has_a_line(name, monkeypatch):
    ap = CLIS[name]._parser()
    text = ap.format_help()
    assert not [m for m in MARKUP if m in text], text
    missing = [a.option_strings or a.dest for a in ap._actions if not (a.help or "").strip()]
    assert not missing
    assert ap.format_usage().startswith(f"usage: python -m mjxgait.{name} ")
    monkeypatch.setattr(sys, "argv", [f"/somewhere/bin/mjxgait-{name}"])
    assert CLIS[name]._parser().format_usage().startswith(f"usage: mjxgait-{name} ")


def test_console_script_names_itself_in_usage():
    script = Path(sys.executable).parent / "mjxgait-simulate"
    if not script.is_file():
        pytest.skip("the package is not installed with its console scripts")
    r = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("usage: mjxgait-simulate "), r.stdout[:200]


def test_progress_off_a_terminal_is_one_line_per_step(capsys):
    from tqdm.auto import tqdm

    def work(argv):
        bar = tqdm(total=3, desc="cma")
        for i in range(3):
            bar.update(1)
            bar.set_postfix(best=f"{i / 10:.2f}")
            if i == 0:
                bar.clear()
                print("[mjxgait] a message", file=sys.stderr)
        bar.close()

    assert run_main(work) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert "[mjxgait] a message" in lines
    steps = [x for x in lines if x.startswith("cma:")]
    assert [s.split("|")[-1].split()[0] for s in steps if "/3" in s][-3:] == ["1/3", "2/3", "3/3"]
    assert sum("3/3" in s for s in steps) == 1 and "best=0.20" in steps[-1]


def test_line_stream_passes_plain_text_unchanged():
    buf = io.StringIO()
    s = LineStream(buf)
    s.write("plain line\n")
    s.write("\rbar 1/2\rbar 1/2 x\rbar 2/2\n")
    s.write("after\n")
    assert buf.getvalue() == "plain line\nbar 1/2 x\nbar 2/2\nafter\n"


def test_ctrl_c_line_has_the_prefix(capsys):
    def interrupted(argv):
        raise KeyboardInterrupt

    def interrupted_run(argv):
        e = KeyboardInterrupt()
        e.run_dir = Path("runs/x")
        raise e

    assert run_main(interrupted) == 130
    assert capsys.readouterr().err == "[mjxgait] interrupted\n"
    assert run_main(interrupted_run) == 130
    assert capsys.readouterr().err == f"[mjxgait] interrupted; continue with --resume {Path('runs/x')}\n"


def _acceptance():
    from mjxgait.analysis.gait.summary import acceptance
    return acceptance({"speed_m_s": 1.2, "cadence_steps_min": None, "stance_fraction": [0.6, None],
                       "foot_load_bw": [0.5, None], "fell": False})


def test_bands_name_their_measure_and_say_not_measurable():
    from mjxgait.output.report import band_results, named_bands
    acc = _acceptance()
    assert acc["cadence"]["pass"] is False                 # the analysis layer: unmeasured fails
    b = named_bands(acc)
    assert b["speed"] == {"speed_m_s": 1.2, "band": [1.0, 1.5], "result": "pass", "pass": True,
                          "clearance": 0.4, "near_edge": False}   # min(1.2 - 1.0, 1.5 - 1.2) / 0.5
    assert b["cadence"]["result"] == "not measurable" and b["cadence"]["pass"] is None
    assert b["stance"]["result"] == "not measurable"       # one foot unmeasured, the other inside
    assert b["foot_load"]["result"] == "fail"              # a measured foot outside the band
    assert b["no_fall"] == {"fell": False, "required": False, "result": "pass", "pass": True}
    assert b["all_pass"] is False
    assert band_results(b) == {"pass": ["speed", "no_fall"], "fail": ["foot_load"],
                               "not_measurable": ["cadence", "stance"], "near_edge": []}
    json.dumps(b, allow_nan=False)


def test_band_clearance_and_near_edge():
    """Clearance = the smallest distance inside the band over the feet, over the band's scale
    (two edges: its width; one edge: the edge's size); a pass closer than 2 % is near an edge."""
    from mjxgait.analysis.gait.summary import EDGE_MARGIN, acceptance, band_scale, clearance
    from mjxgait.output.report import band_results, named_bands, verdict
    assert EDGE_MARGIN == 0.02
    assert band_scale(1.0, 1.5) == 0.5 and band_scale(0.9, None) == 0.9 and band_scale(None, 0.02) == 0.02
    assert clearance(1.2, (1.0, 1.5)) == pytest.approx(0.4)
    assert clearance([0.95, 0.8999], (0.9, None)) == pytest.approx(-0.0001 / 0.9)   # worst foot, outside
    assert clearance(0.01, (None, 0.02)) == pytest.approx(0.5)
    assert clearance([0.9, None], (0.9, None)) is None
    # the shipped human_walk_compliant's knee r on one CPU: 0.9088 passes, 0.98 % of 0.9 inside
    b = named_bands(acceptance({"corr": {"knee": [0.9088, 0.9099], "hip": [0.95, 0.96]},
                                "speed_m_s": 1.09, "fell": False}))
    assert b["corr_knee"]["pass"] and b["corr_knee"]["near_edge"]
    assert b["corr_knee"]["clearance"] == pytest.approx(0.0088 / 0.9, abs=1e-4)
    assert not b["corr_hip"]["near_edge"] and not b["speed"]["near_edge"]   # 0.09 / 0.5 = 18 %
    res = band_results(b)
    assert res["near_edge"] == ["corr_knee"] and "corr_knee" in res["pass"]
    v = verdict({"duration_s": 20.0, "distance_m": 21.8, "speed_m_s": 1.09, "fell": False, "failed": False,
                 "fall_time_s": 20.0, "bands": res})
    assert v == "walks 20 s (21.8 m, 1.09 m/s), 4 of 4 bands pass (1 near an edge: corr_knee)"


def test_sweep_says_why_its_final_best_differs_and_which_way_is_better():
    from types import SimpleNamespace
    from mjxgait.cli.api.sweep import rescored_note
    from mjxgait.scenario.config import load_config
    res = SimpleNamespace(population=16, best_fitness=0.919)
    note = rescored_note(load_config(None), res, None, 0.9054)
    assert note.startswith("best score 0.9054 = the best parameters re-evaluated alone (one 2-s rollout")
    assert "progress bar's 0.919 is the search's score" in note and "batch of 16" in note
    assert note.endswith("Fitness: higher is better")
    robust = rescored_note(load_config(None, ["objective.robust_starts=3"]), res, {"improved": True}, 0.9)
    assert "min over 3 starts" in robust and "after gradient refinement" in robust and "before refinement" in robust


def test_verdict_lines():
    from mjxgait.output.report import band_results, named_bands, verdict
    bands = band_results(named_bands(_acceptance()))
    base = {"duration_s": 20.0, "distance_m": 27.1, "speed_m_s": 1.355, "fell": False, "failed": False,
            "fall_time_s": 20.0, "bands": bands}
    assert verdict(base) == ("walks 20 s (27.1 m, 1.35 m/s), 2 of 5 bands pass, 2 not measurable "
                             "(failing: foot_load)")
    assert verdict({**base, "fell": True, "fall_time_s": 2.61}).startswith("falls at 2.61 s of 20 s, 2 of 5")
    assert verdict({**base, "distance_m": 0.05}).startswith("stands 20 s without walking (0.05 m)")
    assert verdict({**base, "duration_s": 0.3, "distance_m": -0.0488}).startswith("stands 0.3 s without walking")
    assert verdict({**base, "distance_m": -12.0, "speed_m_s": -0.6}).startswith("walks backwards 20 s")
    assert verdict({**base, "failed": True, "distance_m": None}).startswith("fails: non-finite state")
    many = {**bands, "fail": [f"b{i}" for i in range(8)]}
    assert verdict({**base, "bands": many}).endswith("(failing: b0, b1, b2, b3, b4, b5, ...)")


class _Said(list):
    def progress(self):
        from mjxgait.cli.progress import Progress
        said = self

        class Say(Progress):
            def __call__(self, msg):
                said.append(msg)
        return Say()


def test_program_cache_stores_and_loads_a_compiled_program(tmp_path, monkeypatch):
    """A program that calls LAPACK (as MJX's solver does on a CPU) is stored only after a
    fresh process ran it, then loaded instead of compiled; another fingerprint is another
    program; an unreadable file is compiled anew."""
    import jax
    import jax.numpy as jnp
    from mjxgait.cli import program_cache
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path))
    f = jax.jit(lambda x: {"y": jnp.linalg.cholesky(x @ x.T + 4.0 * jnp.eye(3))})
    x = jnp.arange(9.0).reshape(3, 3) / 10
    said = _Said()
    a = program_cache.compile_step(said.progress(), "the test program", f, x, fingerprint="cfg A")
    stored = sorted(tmp_path.glob("mjxgait-program-*.pkl"))
    assert len(stored) == 1 and not list(tmp_path.glob("*.bad")), said
    assert said[0].startswith("compiling the test program") and "stored it in the program cache" in said[-1]
    said.clear()
    b = program_cache.compile_step(said.progress(), "the test program", f, x, fingerprint="cfg A")
    assert said == [said[0]] and said[0].startswith("loaded the test program, compiled, from the program cache")
    np.testing.assert_array_equal(np.asarray(a(x)["y"]), np.asarray(b(x)["y"]))
    program_cache.compile_step(said.progress(), "the test program", f, x, fingerprint="cfg B")     # another config
    assert len(list(tmp_path.glob("mjxgait-program-*.pkl"))) == 2
    stored[0].write_bytes(b"truncated")                                                   # compile anew
    said.clear()
    c = program_cache.compile_step(said.progress(), "the test program", f, x, fingerprint="cfg A")
    assert said[0].startswith("compiling") and np.array_equal(np.asarray(c(x)["y"]), np.asarray(a(x)["y"]))


def test_program_that_fails_in_a_fresh_process_is_never_stored(tmp_path, monkeypatch):
    import jax
    import jax.numpy as jnp
    from mjxgait.cli import program_cache
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(program_cache, "_CHECK", "import sys; sys.exit(1)")
    f, x = jax.jit(lambda x: x * 3.0), jnp.ones(2)
    said = _Said()
    program_cache.compile_step(said.progress(), "the test program", f, x, fingerprint="cfg")
    assert not list(tmp_path.glob("mjxgait-program-*.pkl")) and len(list(tmp_path.glob("*.bad"))) == 1
    said.clear()
    program_cache.compile_step(said.progress(), "the test program", f, x, fingerprint="cfg")     # not checked again
    assert said[0].startswith("compiling") and len(said) == 2


def test_jax_env_is_set_before_jax_loads_in_the_cli_path(tmp_path):
    """The CLIs' compilation cache (issue: it stayed empty): run_main imports no jax, and
    setup_jax_env also configures an already imported jax."""
    code = f"""
import os, sys
os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
from mjxgait.cli.common import run_main, setup_jax_env
run_main(lambda argv: None)
before = "jax" in sys.modules
import jax
setup_jax_env()
print(before, jax.config.jax_compilation_cache_dir == os.environ["JAX_COMPILATION_CACHE_DIR"] != None)
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True"], r.stdout


def test_the_sweep_bar_says_what_a_compile_costs_and_remembers_it(tmp_path, monkeypatch):
    """The shells hand the search's ProgressBar its compile lines: the estimate before the
    first generation, its wall time after (remembered for the next estimate, also when quiet)."""
    from tqdm.auto import tqdm
    from mjxgait.cli.progress import expected_seconds, progress_bar
    from mjxgait.search.callbacks import CompileEvent
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path))
    said = _Said()
    for enabled in (True, False):
        bar = progress_bar(enabled, said.progress())
        bar.bar = tqdm(disable=True)
        bar.on_compile(CompileEvent("the test generation", 8, None))
        bar.on_compile(CompileEvent("the test generation", 8, 2.5 if enabled else 3.5))
        bar.close()
    assert said == ["compiling the test generation (first time: typically 30-120 s on a CPU; cached afterwards); "
                    "the first generation includes it ...", "first generation (compile + run) took 2.5 s"]
    assert expected_seconds("the test generation") == 3.5
