"""``python -m mjxgait.sensitivity`` end to end on the CPU (issue 16 item 3): single_joint,
forward mode w.r.t. sigma_s, checked against the derivative of thesis Eq. 5.1 and against
central finite differences of the same simulator; bad input gives one ``error:`` line.

One CLI run (module fixture, one compiled jvp program: about 70 s of CPU time on 2 cores,
most of it the compile) serves the end-to-end checks, under ``full_check`` (CI's 20-minute
budget; the estimators are checked in tests/test_sensitivity.py); the bad-input checks stop
before any compile and run in CI."""
import json
import math

import pytest

from mjxgait import sensitivity
from mjxgait.analysis.sensitivity import choose_estimator

HORIZON_S = 8.0
SIGMA_S = 75.0            # single_joint.toml: mlr.sigma_s (0.6 Hz by Eq. 5.1)


def eq51_dfds(sigma_s: float) -> float:
    """d f / d sigma_s [Hz per unit] of Eq. 5.1, sigma_s = 198.5 f^2 + 3.5:
    f = sqrt((sigma_s - 3.5) / 198.5), df/dsigma_s = 1 / (2 * 198.5 * f)."""
    return 1.0 / (2.0 * 198.5 * math.sqrt((sigma_s - 3.5) / 198.5))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sensitivity") / "single_joint"
    rc = sensitivity.main(["single_joint", "--quiet", "--estimator", "fwd", "--wrt", "rg.sigma_s",
                           "--seeds", "2", "--fd-check", "rg.sigma_s", "--set", f"duration_s={HORIZON_S}",
                           "--out", str(out)])
    doc = json.loads((out / "sensitivity.json").read_text()) if rc == 0 else None
    return rc, out, doc


def _cell(doc, key, measure="rhythm_hz", param="rg.sigma_s"):
    s = doc["sensitivity"]
    return s[key][s["rows"].index(param)][s["cols"].index(measure)]


@pytest.mark.full_check
def test_writes_the_three_outputs(run):
    rc, out, doc = run
    assert rc == 0
    assert (out / "sensitivity.png").stat().st_size > 5000 and (out / "top10.md").is_file()
    assert "## rhythm_hz [Hz]" in (out / "top10.md").read_text()
    assert doc["lifted"] == {"mlr.sigma_s": {"param": "rg.sigma_s", "value": SIGMA_S}}
    assert doc["point"]["rg.sigma_s"] == SIGMA_S and doc["horizon_s"] == HORIZON_S
    assert doc["estimator"]["name"] == "fwd" and doc["estimator"]["seeds"] == 2
    assert doc["device"].startswith("cpu") and doc["wall_s"] > 0 and doc["code_version"]
    s = doc["sensitivity"]
    assert s["rows"] == ["rg.sigma_s"] and "rhythm_hz" in s["cols"] and "speed_m_s" in s["cols"]
    assert len(s["per_seed"]) == 2 and len(doc["measures"]) == len(s["cols"])
    assert doc["top"]["rhythm_hz"][0]["param"] == "rg.sigma_s"
    assert doc["top"]["rhythm_hz"][0]["significant"]
    # normalised = derivative x range of rg.sigma_s ([5, 250])
    assert math.isclose(_cell(doc, "normalized_mean"), 245.0 * _cell(doc, "mean"), rel_tol=1e-6)


@pytest.mark.full_check
def test_sigma_s_derivative_matches_eq51(run):
    """The rhythm's frequency and its sigma_s derivative against Eq. 5.1 (thesis §5.1)."""
    _, _, doc = run
    f = next(m["value"] for m in doc["measures"] if m["name"] == "rhythm_hz")
    assert abs(f / math.sqrt((SIGMA_S - 3.5) / 198.5) - 1) < 0.01, f
    d, se, exact = _cell(doc, "mean"), _cell(doc, "se"), eq51_dfds(SIGMA_S)
    assert abs(d / exact - 1) < 0.05, (d, exact)
    assert abs(_cell(doc, "at_point") / exact - 1) < 0.05
    assert se is not None and 0 < se < 0.02 * abs(d)


@pytest.mark.full_check
def test_derivative_matches_central_finite_differences(run):
    """jvp of the simulator vs central differences of the same simulator (step 0.4 % of
    the range, ~1 sigma_s unit): smooth in sigma_s, so they agree closely."""
    _, _, doc = run
    c = doc["fd_check"]["rg.sigma_s"]["rhythm_hz"]
    assert abs(c["at_point"] / c["fd"] - 1) < 0.005, c
    assert abs(c["estimate"] / c["fd"] - 1) < 0.02, c


@pytest.mark.full_check
def test_contact_is_detected_and_auto_would_pick_es(run):
    """single_joint hangs in the harness with its feet touching the floor: the first-order
    body measures go through contact (overflowing tangents); auto picks ES there."""
    _, _, doc = run
    assert doc["ground_contact"] is True and doc["peak_foot_load_bw"] > 0.5
    assert 0 < doc["joint_limit_fraction"] <= 1
    assert choose_estimator(ground_contact=True)[0] == "es"
    assert any("ground contact" in n for n in doc["notes"])
    # the overflowing tangents are not reported (null), the rhythm's is
    s = doc["sensitivity"]
    assert s["mean"][0][s["cols"].index("rms_hip_r_deg")] is None


@pytest.mark.parametrize("args, msg", [
    (["single_joint", "--set", "mlr.sigmas=3"], "unknown config key 'mlr.sigmas'"),
    (["no_such_config"], "config not found"),
    (["single_joint", "--seeds", "1"], "--seeds must be >= 2"),
    (["single_joint", "--wrt", "nope.*"], "matches no free parameter"),
    (["single_joint", "--measures", "speed"], "unknown measure(s) ['speed']"),
    (["single_joint", "--estimator", "es", "--sigma", "0"], "--sigma 0 is not possible"),
    (["single_joint", "--params", "/nonexistent/p.json"], "not found"),
])
def test_bad_input_is_one_error_line(args, msg, capsys, tmp_path):
    assert sensitivity.main(args + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and msg in err[0], err


def test_non_finite_params_and_existing_output(capsys, tmp_path):
    p = tmp_path / "p.json"
    p.write_text(json.dumps({"params": {"hip.mn.theta": float("nan")}}))
    assert sensitivity.main(["single_joint", "--params", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not finite" in err[0]
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("")
    assert sensitivity.main(["single_joint", "--out", str(busy)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0] and not (busy / "sensitivity.json").exists()
