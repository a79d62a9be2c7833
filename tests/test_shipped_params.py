"""Every shipped parameter file reproduces what it claims (mjxgait.output.shipped): its
``meta.check`` block, re-simulated as ``simulate`` does under the installed (locked)
versions: no fall where none is claimed, distance, speed, foot load, stance and cadence
within the tolerances its start jitter gave, and every acceptance band it claims. Every file
is re-simulated here, in CI.

The suite compiles at XLA's -O0 (tests/conftest.py), which rounds differently from the
default level the files were recorded at, as another CPU does. The claims are made to hold
there: a band is claimed only when it clears its edge by 2 % of its scale in the recorded run
and in 10 runs from starts moved by 1e-6, and each tolerance is at least 1.5 x the largest
deviation of those runs. So no re-run at the recording's optimisation level is needed, and a
failure here is a claim that does not hold on another machine.

Also: the claim rules themselves (margin, tolerance, spread defects) on made-up runs."""
import functools
import json
from pathlib import Path

import numpy as np
import pytest

from mjxgait.output import shipped

PARAMS = sorted((Path(__file__).resolve().parents[1] / "sweeps" / "params").glob("*.json"))
# files of one config share the compiled rollout (one Experiment per config, below)
PARAMS.sort(key=lambda p: (shipped.check_config_name(p), p.stem))


@functools.lru_cache(maxsize=None)
def experiment(config: str):
    return shipped.experiment(config)


def test_every_shipped_file_records_its_check_and_versions():
    assert PARAMS
    for p in PARAMS:
        meta = json.loads(p.read_text()).get("meta", {})
        assert {"check", "versions"} <= set(meta), f"{p.name}: run scripts/record_shipped.py"
        assert {"mujoco", "mujoco-mjx", "jax", "jaxlib"} <= set(meta["versions"]), p.name
        c = meta["check"]
        assert {"fell", "distance_m", "foot_load_bw", "stance_fraction", "cadence_steps_min",
                "bands_pass", "bands_near_edge", "tolerance", "jitter", "defects", "duration_s",
                "config"} <= set(c), f"{p.name}: record it again (scripts/record_shipped.py)"
        # a shipped gait is one gait: no fall in some jittered runs only, spreads within 5 %
        assert c["defects"] == [], f"{p.name}: {c['defects']}"
        assert c["jitter"]["runs"] == shipped.JITTER_RUNS and c["jitter"]["eps"] == shipped.JITTER_EPS
        for k, sp in c["jitter"]["spread"].items():
            assert sp is None or sp <= shipped.MAX_SPREAD, (p.name, k, sp)
        assert not set(c["bands_pass"]) & set(c["bands_near_edge"]), p.name
        assert set(c["tolerance"]) == set(shipped.TOLERANCE), p.name


@pytest.mark.slow
@pytest.mark.parametrize("path", PARAMS, ids=[p.stem for p in PARAMS])
def test_shipped_file_reproduces_its_claims(path):
    rec = json.loads(path.read_text())["meta"]["check"]
    got = shipped.measure(path, ex=experiment(rec["config"]))
    bad = shipped.compare(rec, got)
    assert not bad, f"{path.name} under {got['versions']}: " + "; ".join(bad)


def test_compare_reports_each_kind_of_drift():
    rec = {"duration_s": 20.0, "fell": False, "distance_m": 20.0, "speed_m_s": 1.0,
           "foot_load_bw": 0.99, "stance_fraction": [0.60, 0.60], "cadence_steps_min": 110.8,
           "bands_pass": ["cadence", "speed"]}
    same = dict(rec, fall_time_s=20.0, bands_pass=["cadence", "speed", "flight"])
    assert shipped.compare(rec, same) == []
    # the drift the install issue saw on human_walk_cpg: cadence 110.8 -> 114.1
    moved = dict(same, cadence_steps_min=114.1, stance_fraction=[0.60, 0.62], bands_pass=["speed"])
    bad = shipped.compare(rec, moved)
    assert len(bad) == 3 and "cadence" in bad[0] + bad[1] + bad[2]
    assert any("bands claimed but failing now: cadence" == b for b in bad)
    fell = dict(same, fell=True, fall_time_s=3.2)
    assert shipped.compare(rec, fell) == ["fell: recorded False, re-simulated True (at 3.2 s)"]
    # inside the tolerance: 0.5 % cadence, 0.005 stance
    near = dict(same, cadence_steps_min=110.8 * 1.005, stance_fraction=[0.605, 0.595])
    assert shipped.compare(rec, near) == []
    # a measure that became unmeasurable (None) is drift too
    assert shipped.compare(rec, dict(same, cadence_steps_min=None))
    # a recorded tolerance (from the start jitter) replaces the default one
    wide = dict(rec, tolerance={"distance_m": 1.0, "speed_m_s": 0.05, "cadence_steps_min": 5.0,
                                "foot_load_bw": 0.02, "stance_fraction": 0.01})
    assert shipped.compare(wide, moved) == [
        "stance_fraction: recorded [0.6, 0.6], re-simulated [0.6, 0.62] (tolerance 0.01)",
        "bands claimed but failing now: cadence"]
    assert shipped.compare(wide, dict(same, distance_m=20.9, cadence_steps_min=114.1)) == []
    assert shipped.compare(wide, dict(same, distance_m=21.1)) == [
        "distance_m: recorded 20.0, re-simulated 21.1 (tolerance 1.0)"]


def _run(dist, cad, knee, fell=False, stance=(0.6, 0.6)):
    return {"fell": fell, "fall_time_s": 20.0, "distance_m": dist, "speed_m_s": dist / 20,
            "foot_load_bw": 1.0, "stance_fraction": list(stance), "cadence_steps_min": cad,
            "bands": {"corr_knee": [knee, knee], "speed": dist / 20}}


def _plain(dist, cad, knee, fell=False):
    r = _run(dist, cad, knee, fell)
    bands = [b for b, ok in (("corr_knee", knee >= 0.9), ("speed", 1.0 <= dist / 20 <= 1.5),
                             ("no_fall", not fell)) if ok]
    return dict(r, bands_pass=bands, band_values=r.pop("bands"))


def test_claims_need_margin_in_every_jittered_run():
    """corr_knee >= 0.9 (scale 0.9, margin 0.018): 0.93 in the plain run, but one jittered run
    at 0.91 (inside by 1.1 %) -> passes, not claimed; speed 1.1 m/s in [1, 1.5] (inside by 20 %)
    -> claimed; no_fall claimed when no run falls."""
    plain = _plain(22.0, 110.0, 0.93)
    runs = [_run(22.0 + 0.1 * i, 110.0 - 0.2 * i, 0.93 if i else 0.91) for i in range(10)]
    claimed, near, tol = shipped.claims(plain, runs)
    assert claimed == ["no_fall", "speed"] and near == ["corr_knee"]
    # tolerance: max(default, 1.5 x largest deviation): distance 1.5 x 0.9 m > 2 % x 22 m
    assert tol["distance_m"] == pytest.approx(1.35) and tol["cadence_steps_min"] == pytest.approx(2.7)
    assert tol["stance_fraction"] == shipped.TOLERANCE["stance_fraction"]      # no deviation: the default
    assert tol["foot_load_bw"] == shipped.TOLERANCE["foot_load_bw"]
    runs[3] = _run(22.0, 110.0, 0.93, fell=True)
    assert "no_fall" in shipped.claims(plain, runs)[1]


def test_spread_defects():
    plain = _plain(20.0, 100.0, 0.95)
    calm = [_run(20.0 + 0.05 * i, 100.0 + 0.1 * i, 0.95) for i in range(10)]
    assert shipped.spread(plain, calm, "distance_m") == pytest.approx(0.45 / 20.0)
    assert shipped.spread_defects(plain, calm) == []
    # the default gait's measured case: 1.74 .. 1.91 m around 1.77 m (9.5 %)
    wild = [_run(d, 118.0, 0.95) for d in np.linspace(1.7421, 1.9105, 10)]
    bad = shipped.spread_defects(_plain(1.7703, 118.0, 0.95), wild)
    assert len(bad) == 1 and bad[0].startswith("distance_m spreads by 9.5 % (> 5 %)")
    some_fall = calm[:9] + [_run(12.0, 100.0, 0.95, fell=True)]
    assert any("falls in 1 of 10" in b for b in shipped.spread_defects(plain, some_fall))
    # a gait that falls in every run (a push test) is one gait
    assert not [b for b in shipped.spread_defects(_plain(3.0, 86.0, 0.95, fell=True),
                                                  [_run(3.0, 86.0, 0.95, fell=True)] * 10) if "falls" in b]


def test_jitter_starts_move_every_coordinate_by_at_most_eps():
    ex = experiment("default")
    from mjxgait.body import sim
    d0 = sim.initial_data(ex.gm, ex.sim_cfg)
    d = shipped.jitter_starts(ex, runs=3, eps=1e-6, seed=0)
    dq = np.asarray(d.qpos) - np.asarray(d0.qpos)[None]
    dv = np.asarray(d.qvel) - np.asarray(d0.qvel)[None]
    assert dq.shape == (3, ex.gm.mj_model.nq) and dv.shape == (3, ex.gm.mj_model.nv)
    ulp = 2.0 ** -23 * np.maximum(1.0, np.abs(np.asarray(d0.qpos)))      # float32 rounding of the sum
    assert np.all(np.abs(dq) <= 1e-6 + ulp) and np.all(np.abs(dv) <= 1e-6 + ulp[0])
    assert np.all(np.any(dq != 0, axis=1)) and len({tuple(r) for r in dq}) == 3   # distinct starts
    same = shipped.jitter_starts(ex, runs=3, eps=1e-6, seed=0)
    np.testing.assert_array_equal(np.asarray(same.qpos), np.asarray(d.qpos))       # deterministic
    # the forward pass made the derived state consistent: contact geometry follows qpos
    np.testing.assert_allclose(np.asarray(d.xpos)[0], np.asarray(d0.xpos), atol=1e-5)


def test_check_block_and_write_check_keep_the_rest_of_the_file(tmp_path):
    """record()'s pure part: the block claims with margin, names the defects, and is written
    into meta.check / meta.versions with every other entry of the file kept."""
    plain = dict(_plain(1.7703, 118.0, 0.95), config="default", duration_s=2.0, bands_total=26,
                 versions={"jax": "x", "jaxlib": "x", "mujoco": "y", "mujoco-mjx": "y"})
    wild = [_run(d, 118.0, 0.95) for d in np.linspace(1.7421, 1.9105, 10)]
    block = shipped.check_block(plain, wild)
    assert "band_values" not in block and block["defects"] and block["jitter"]["runs"] == 10
    assert block["jitter"]["distance_m"] == [1.7421, 1.9105] and block["jitter"]["spread"]["distance_m"] == 0.0951
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"params": {"a": 1.0}, "meta": {"found_by": "a search"}}))
    shipped.write_check(p, block)
    doc = json.loads(p.read_text())
    assert doc["params"] == {"a": 1.0} and doc["meta"]["found_by"] == "a search"
    assert doc["meta"]["versions"]["mujoco"] == "y" and "versions" not in doc["meta"]["check"]
    assert doc["meta"]["check"]["bands_pass"] == block["bands_pass"]
