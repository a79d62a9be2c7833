"""SCONE .par files (mjxgait/core/par_file.py): the format spot writes, a round trip through
our writer and reader, the names checked against the controller's spec, and each bad input
as one ``error:`` line (also through ``simulate --params``'s loader). No jit.

tests/data/handwritten_sample.par is a hand-written sample with made-up numbers, not
SCONE's file. It uses SCONE's layout: the name padded, then tabs, with a trailing tab. Its
last line is separated by spaces, which spot's reader also accepts.
"""
import warnings
from pathlib import Path

import numpy as np
import pytest

from mjxgait.core import par_file as pf
from mjxgait.core.errors import ConfigWarning
from mjxgait.core.params import Param, ParamError, ParamSpec
from mjxgait.spinal.scone_table import scone_gait_spec

DATA = Path(__file__).parent / "data"
SAMPLE = DATA / "handwritten_sample.par"
SMALL = ParamSpec((
    Param("scone.stance_load_threshold", 0.1, 0.001, 1.0),
    Param("scone.S00111.soleus.KF", 1.2, -10.0, 10.0),
    Param("scone.S11111.tib_ant-soleus.KF", -0.3, -10.0, 10.0),
    Param("scone.landing_threshold", 0.0, -1.0, 1.0, free=False),
    Param("other.gain", 1.0, 0.0, 2.0, free=False),
))
GOOD = ("pelvis_tilt.offset\t-0.05\t-0.05\t0\t\n"
        "stance_load_threshold\t0.2\t0.2\t0\t\n"
        "S00111.soleus.KF\t1.05\t1.0\t0.1\t\n"
        "S11111.tib_ant-soleus.KF\t-0.055\t-0.05\t0.1\t\n")


def write(tmp_path, text: str, name: str = "x.par") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_sample_file():
    e = pf.read_par(SAMPLE)
    assert [x.name for x in e] == ["pelvis_tilt.offset", "stance_load_threshold", "S00111.soleus.KF",
                                   "S11111.tib_ant-soleus.KF"]
    assert (e[1].value, e[1].mean, e[1].std) == (0.2, 0.21, 0.0001)
    assert (e[3].value, e[3].mean, e[3].std) == (-0.055, -0.056, 0.00015)
    theta, off = pf.load_par_values(SMALL, SAMPLE)
    np.testing.assert_allclose(theta, [0.2, 1.05, -0.055], rtol=1e-7)
    assert off == {"pelvis_tilt": -0.05}


def test_round_trip(tmp_path):
    """Write the 29 free parameters (plus initial-state offsets) in SCONE's layout, read them
    back: same names in the same order, same values to float32 precision."""
    spec = scone_gait_spec()
    rng = np.random.default_rng(3)
    theta = rng.uniform(spec.lower(), spec.upper()).astype(np.float32)
    offsets = {"pelvis_tilt": -0.0533, "knee_angle_l": 0.154}
    path = pf.save_par(spec, tmp_path / "best.par", theta, offsets=offsets,
                       std={n: 1e-4 for n in spec.free_names})
    lines = path.read_text().splitlines(keepends=True)
    w = max(len(n) - len("scone.") for n in spec.free_names)
    assert len(lines) == 2 + spec.n_free
    for ln in lines:                          # name padded to the longest, 3 tab-led numbers, tab
        name, rest = ln[:w], ln[w:]
        assert rest.startswith("\t") and rest.endswith("\t\n") and rest.count("\t") == 4, repr(ln)
        assert name.rstrip() == name.strip() and " " not in name.strip()
    back, off = pf.load_par_values(spec, path)
    np.testing.assert_allclose(back, theta, rtol=2e-7, atol=0)
    assert off == offsets
    names = [e.name for e in pf.read_par(path)]
    assert names[:2] == ["pelvis_tilt.offset", "knee_angle_l.offset"]
    assert names[2:] == [n[len("scone."):] for n in spec.free_names]
    # our writer reproduces a file it reads, byte for byte
    text = path.read_text()
    assert pf.format_par(pf.parse_par(text)) == text
    assert pf.format_par(pf.read_par(SAMPLE)).splitlines()[0].split("\t")[1:4] == ["-0.05", "-0.049", "5e-05"]


def test_values_change_the_vector(tmp_path):
    a = pf.load_par(SMALL, write(tmp_path, GOOD), warn_offsets=False)
    b = pf.load_par(SMALL, write(tmp_path, GOOD.replace("1.05", "2.5"), "b.par"), warn_offsets=False)
    assert a[1] == np.float32(1.05) and b[1] == np.float32(2.5) and a[0] == b[0]


@pytest.mark.parametrize("text, match", [
    (GOOD + "S00111.soleus.KX\t1\t1\t0\t\n", r"1 unknown parameter name\(s\): S00111\.soleus\.KX$"),
    (GOOD + "foot.offset\t1\t1\t0\t\n", r"unknown parameter name\(s\): foot\.offset$"),
    (GOOD.replace("S00111.soleus.KF\t1.05\t1.0\t0.1\t\n", ""), r"1 missing parameter name\(s\): S00111\.soleus\.KF$"),
    (GOOD.replace("stance_load_threshold\t0.2\t0.2\t0\t\n", "").replace("S00111.soleus.KF\t1.05\t1.0\t0.1\t\n", ""),
     r"2 missing parameter name\(s\): stance_load_threshold, S00111\.soleus\.KF$"),
    (GOOD.replace("1.05", "nan"), r"line 3: value of 'S00111\.soleus\.KF' is not finite: nan$"),
    (GOOD.replace("\t0.1\t\n", "\tinf\t\n", 1), r"line 3: std of 'S00111\.soleus\.KF' is not finite: inf$"),
    (GOOD.replace("\t-0.05\t0\t\n", "\t-0.05\t\n", 1), r"line 1 is malformed: expected 'name value mean std', got 3"),
    (GOOD.replace("1.05", "1,05"), r"line 3 is malformed: value of 'S00111\.soleus\.KF' is not a number: '1,05'$"),
    (GOOD + "S00111.soleus.KF\t1\t1\t0\t\n", r"line 5: parameter 'S00111\.soleus\.KF' appears twice$"),
    ("\n\n", r"no parameters$"),
    (GOOD.replace("stance_load_threshold\t0.2", "stance_load_threshold\t5"), r"out of bounds: scone\.stance_load_threshold=5\.0"),
])
def test_bad_input_is_one_error_line(tmp_path, text, match):
    path = write(tmp_path, text)
    with pytest.raises(ParamError, match=match) as e:
        pf.load_par(SMALL, path, warn_offsets=False)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"parameter file {path}")


def test_missing_file_and_wrong_controller(tmp_path):
    with pytest.raises(ParamError, match="parameter file not found"):
        pf.load_par(SMALL, tmp_path / "none.par")
    other = ParamSpec((Param("reflex.gh.kp", 1.0, 0.0, 5.0),))
    with pytest.raises(ParamError, match=r'3 unknown parameter name\(s\).*controller.arch = "scone_gait"'):
        pf.load_par(other, write(tmp_path, GOOD))


def test_offsets_and_fixed_values_warn(tmp_path):
    path = write(tmp_path, GOOD + "landing_threshold\t0.3\t0.3\t0\t\n")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        pf.load_par(SMALL, path)
    msgs = [str(x.message) for x in w if issubclass(x.category, ConfigWarning)]
    assert len(msgs) == 2
    assert "keeps fixed" in msgs[0] and "landing_threshold" in msgs[0]
    assert "1 initial-state offset(s) (pelvis_tilt.offset)" in msgs[1] and "not applied" in msgs[1]


def test_simulate_params_dispatch(tmp_path, capsys):
    """``--params FILE.par`` goes through cli.common.load_params to this loader; a bad
    name ends the command with exactly one ``error:`` line (exit 2)."""
    from mjxgait.cli.common import load_params, run_main
    good = write(tmp_path, GOOD)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        np.testing.assert_array_equal(load_params(SMALL, good), pf.load_par(SMALL, good, warn_offsets=False))
    bad = write(tmp_path, GOOD + "S00111.soleus.KX\t1\t1\t0\t\n", "bad.par")
    rc = run_main(lambda argv: load_params(SMALL, bad))
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("error: parameter file") and err[0].endswith("S00111.soleus.KX")
