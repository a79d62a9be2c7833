"""The shipped files whose re-simulation is not in the default CI run (``full_check``: one
more compile per config than CI's 20 minutes hold): they reproduce their ``meta.check`` too
(test_shipped_params.py holds the shared check and the CI set). Run with
``pytest -m full_check tests/test_shipped_params_full.py``."""
import pytest

from test_shipped_params import IN_CI, PARAMS, check

FULL = [p for p in PARAMS if p not in IN_CI]


def test_the_two_sets_cover_every_shipped_file():
    assert sorted(FULL + IN_CI) == sorted(PARAMS) and FULL and IN_CI


@pytest.mark.slow
@pytest.mark.full_check
@pytest.mark.parametrize("path", FULL, ids=[p.stem for p in FULL])
def test_file_reproduces_its_recorded_numbers(path, request):
    from conftest import rerun_at_default_xla
    if rerun_at_default_xla(request):        # recorded at XLA's default optimisation level
        return
    check(path)
