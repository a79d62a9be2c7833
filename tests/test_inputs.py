"""Bad user input: one ``error:`` line and exit 2, found before any compile (issue 14).

Every case here fails within the checks at the start of ``simulate`` / ``sweep``; the
module's runtime (a fraction of a second per case) is the proof that nothing compiled."""
import json
import os
import time
import warnings

import numpy as np
import pytest

from mjxgait.cli import simulate, sweep
from mjxgait.cli.common import load_params, run_main
from mjxgait.scenario.config import ConfigWarning, load_config, to_toml

TINY = ["duration_s=0.3", "objective.skip_s=0.1", "optimizer.population=4", "output.video=false"]


def sets(*kv):
    return [a for s in kv for a in ("--set", s)]


def one_error(capsys, rc, *needles):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err and "compiling" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize("main", [simulate.main, lambda a: sweep.main(a[1:])], ids=["simulate", "sweep"])
@pytest.mark.parametrize("override, needle", [
    ("duration_s=1e9", "duration_s"), ("duration_s=0", "duration_s"), ("harness.k=-1", "harness.k"),
    ("harness.rest_length=-0.5", "harness.rest_length"), ("sim.timestep=1.0", "sim.timestep"),
    ("objective.weights.alive=oops", "objective.weights.alive"), ("seed=-3", "seed"),
])
def test_out_of_range_values(main, override, needle, tmp_path, capsys):
    t0 = time.perf_counter()
    one_error(capsys, main(["default", "--out", str(tmp_path / "o"), *sets(override)]), needle)
    assert time.perf_counter() - t0 < 5.0
    assert not (tmp_path / "o").exists()            # nothing written for a bad config


def test_out_is_a_file_or_unwritable(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    one_error(capsys, simulate.main(["default", "--out", str(f)]), "existing file")
    one_error(capsys, sweep.main(["--out", str(f)]), "existing file")
    one_error(capsys, simulate.main(["default", "--out", str(f / "sub")]), "not writable")
    one_error(capsys, sweep.main(["--out", str(f / "sub")]), "not writable")
    if os.geteuid() != 0:                             # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        one_error(capsys, simulate.main(["default", "--out", str(ro / "run")]), "not writable")


def test_simulate_refuses_a_non_empty_folder(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text("{}")
    one_error(capsys, simulate.main(["default", "--out", str(run)]), "not empty", "--force")
    assert (run / "summary.json").read_text() == "{}"
    one_error(capsys, sweep.main(["--out", str(run)]), "not empty")
    (run / "checkpoint.npz").write_bytes(b"")
    one_error(capsys, sweep.main(["--out", str(run)]), "--resume")


def test_corrupt_checkpoint_on_resume(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(to_toml(load_config(None, TINY)))
    for junk in (b"", b"PK\x03\x04 not a zip", b"\x93NUMPY garbage"):
        (run / "checkpoint.npz").write_bytes(junk)
        one_error(capsys, sweep.main(["--resume", str(run)]), "corrupt", str(run))
    np.savez(run / "checkpoint.npz", something=np.zeros(3))          # a valid npz, not ours
    one_error(capsys, sweep.main(["--resume", str(run)]), "corrupt")


def test_checkpoint_of_other_settings_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(to_toml(load_config(None, TINY)))
    meta = {"generation": 1, "config": {"population": 999}}
    np.savez(run / "ck.npz", meta=np.array(json.dumps(meta)), key=np.zeros(2, np.uint32),
             history=np.zeros((0, 9)), leaf_0=np.zeros(2))
    (run / "ck.npz").rename(run / "checkpoint.npz")
    one_error(capsys, sweep.main(["--resume", str(run)]), "other optimizer settings")


def test_open_table_overrides_merge_key_by_key():
    base = load_config("muscle8_walk").objective.weights
    w = load_config("muscle8_walk", ["objective.weights.alive=3"]).objective.weights
    assert w == {**base, "alive": 3} and len(base) > 1
    # an inline table is an explicit replacement
    assert load_config("muscle8_walk", ["objective.weights={alive=3}"]).objective.weights == {"alive": 3}
    opts = load_config(None, ["controller.arch=reflex", "controller.options.delays=false"])
    assert opts.controller.options == {"delays": False}


def test_skip_longer_than_the_run_is_clamped_with_a_warning(capsys):
    with pytest.warns(ConfigWarning, match="skip_s"):
        cfg = load_config("muscle8_walk", ["duration_s=2"])
    assert cfg.objective.skip_s == pytest.approx(0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_config("muscle8_walk").objective.skip_s == 2.0     # 10-s run: untouched
    # the CLIs print it as one 'warning:' line
    assert run_main(lambda a: load_config("muscle8_walk", ["duration_s=2"]) and 0) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: objective.skip_s")


def test_parameter_file_missing_a_parameter(tmp_path, capsys):
    from mjxgait.scenario.experiment import build_experiment
    ex = build_experiment(load_config(None, TINY))
    full = ex.spec.to_dict(ex.spec.defaults(free_only=True))
    gone = ex.spec.free_names[1]
    doc = {"params": {k: v for k, v in full.items() if k != gone}}
    p = tmp_path / "p.json"
    p.write_text(json.dumps(doc))
    with pytest.warns(ConfigWarning, match=gone.replace(".", r"\.")):
        th = load_params(ex.spec, p)
    assert np.array_equal(th, ex.spec.defaults(free_only=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (tmp_path / "all.json").write_text(json.dumps({"params": full}))
        load_params(ex.spec, tmp_path / "all.json")                    # complete: no warning
    one_error(capsys, simulate.main(["default", "--strict", "--params", str(p), "--out", str(tmp_path / "o"),
                                     *sets(*TINY)]), gone, "--strict")
