"""The compliant muscle and the Bhargava 2004 energy model against OpenSim 4.6
(DeGrooteFregly2016Muscle, Bhargava2004SmoothedMuscleMetabolics), every right-leg muscle of
gait2d (the left ones are identical), on isometric holds at 5 lengths, ramps at
+-0.5 v_max, an activation step and 2 s of the shipped human_walk gait's MTU trajectory.
Pass: tendon force RMS <= 3 % F_max, fibre length RMS <= 5 % l_opt, energy within 10 %
(issue 22). The table is in docs/results/muscle_opensim.md."""
import pytest

pytest.importorskip("opensim")

import importlib.util  # noqa: E402
from pathlib import Path  # noqa: E402

from mjxgait.benchmarks import opensim_muscle as om  # noqa: E402

_spec = importlib.util.spec_from_file_location(
    "opensim_muscle_check", Path(__file__).resolve().parents[1] / "scripts" / "opensim_muscle_check.py")
check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check)
MUSCLES, gait_input = check.MUSCLES, check.gait_input


#: CI checks the compliant ankle muscles of the shipped configs and the vasti; the other
#: five right-leg muscles run under ``pytest -m full_check`` (all nine passed here, see the
#: table in docs/results/muscle_opensim.md).
CI_MUSCLES = ("soleus_r", "gastroc_r", "tib_ant_r", "vasti_r")


@pytest.mark.parametrize("muscle", [m if m in CI_MUSCLES else pytest.param(m, marks=pytest.mark.full_check)
                                    for m in MUSCLES])
def test_muscle_matches_opensim(muscle):
    p = om.h0918_params(muscle)
    cs = om.cases(muscle, p, gait_input(muscle))
    assert [c.name for c in cs][-1] == "gait" and len(cs) == 9
    for c in cs:
        r = om.compare(p, c)
        assert r["force_rms_fmax"] <= 0.03, r
        assert r["fiber_rms_lopt"] <= 0.05, r
        assert r["energy_rel"] <= 0.10, r
        assert r["energy_opensim_j"] > 0.5, r            # the energy is not trivially 0
