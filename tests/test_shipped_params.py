"""Every shipped parameter file reproduces what it claims (mjxgait.output.shipped): its
``meta.check`` block, re-simulated as ``simulate`` does under the installed (locked)
versions: no fall where none is claimed, distance, speed, foot load, stance, cadence, and
every acceptance band it says passes. Also: the comparison itself catches drift."""
import json
from pathlib import Path

import pytest

from mjxgait.output import shipped

PARAMS = sorted((Path(__file__).resolve().parents[1] / "sweeps" / "params").glob("*.json"))
# one rollout program per (config, duration): files of one config share the compile
PARAMS.sort(key=lambda p: (shipped.check_config_name(p), p.stem))


#: files CI re-simulates: the two harness-free gaits (the numbers that drifted; the muscle8
#: walk's file walks 10 s in tests/test_shipped_gait.py). The other files' checks (the
#: variants of these configs, robust and h200, and muscle8_walk's numbers) are marked ``full_check``
#: (tests/test_shipped_params_full.py): the suite's 20-minute CI budget cannot hold them; run
#: them with ``pytest -m full_check`` or ``scripts/record_shipped.py --check``.
CI_FILES = ("human_walk", "human_walk_cpg")


def check(path):
    rec = json.loads(path.read_text())["meta"]["check"]
    got = shipped.measure(path)
    bad = shipped.compare(rec, got)
    assert not bad, f"{path.name} under {got['versions']}: " + "; ".join(bad)


IN_CI = [p for p in PARAMS if p.stem in CI_FILES]


def test_every_shipped_file_records_its_check_and_versions():
    assert PARAMS
    for p in PARAMS:
        meta = json.loads(p.read_text()).get("meta", {})
        assert {"check", "versions"} <= set(meta), f"{p.name}: run scripts/record_shipped.py"
        assert {"mujoco", "mujoco-mjx", "jax", "jaxlib"} <= set(meta["versions"]), p.name
        assert {"fell", "distance_m", "foot_load_bw", "stance_fraction", "cadence_steps_min",
                "bands_pass", "duration_s", "config"} <= set(meta["check"]), p.name


@pytest.mark.slow
@pytest.mark.parametrize("path", IN_CI, ids=[p.stem for p in IN_CI])
def test_shipped_file_reproduces_its_recorded_numbers(path, request):
    # recorded by `simulate` at XLA's default optimisation level; the gaits are chaotic enough
    # that the suite's -O0 round-off moves muscle8_walk's stance by 0.01 (tests/conftest.py)
    from conftest import rerun_at_default_xla
    if rerun_at_default_xla(request):
        return
    check(path)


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
