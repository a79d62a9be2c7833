"""The notebooks run top to bottom on tiny settings (nbclient), using only the public API."""
import re
from pathlib import Path

import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(p.name for p in NB_DIR.glob("*.ipynb"))


#: CI executes the quickstart; the others (50-140 s each on 2 cores) run under
#: ``pytest -m full_check`` for CI's 20-minute budget.
CI_NOTEBOOKS = ("quickstart.ipynb",)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n if n in CI_NOTEBOOKS else pytest.param(n, marks=pytest.mark.full_check)
                                  for n in NOTEBOOKS])
def test_notebook_executes(name, monkeypatch, tmp_path):
    import nbformat
    from nbclient import NotebookClient
    # Tiny runs made by the notebooks themselves. 0.3 s with skip 0.1 s (sim_args in the
    # notebooks) and population 4 are the settings that tests/test_architectures_in_rollout.py
    # and tests/test_cli.py compile earlier in the session, so the kernels (which inherit
    # JAX_COMPILATION_CACHE_DIR) load those programs from the cache instead of compiling.
    monkeypatch.delenv("MJXGAIT_NB_RUN", raising=False)
    monkeypatch.setenv("MJXGAIT_NB_DURATION", "0.3")
    monkeypatch.setenv("MJXGAIT_NB_POPULATION", "4")
    monkeypatch.setenv("MJXGAIT_NB_GENERATIONS", "2")
    monkeypatch.setenv("TMPDIR", str(tmp_path))      # the notebooks' run folders (tempfile.mkdtemp)
    nb = nbformat.read(NB_DIR / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NB_DIR)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, [f"{e['ename']}: {e['evalue']}" for e in errors]
    # the kernel has ended: the run folders it made are gone (nothing left in /tmp)
    assert not list(tmp_path.glob("mjxgait-nb-*")), sorted(p.name for p in tmp_path.iterdir())


def test_every_temporary_run_folder_is_removed_at_the_end():
    """A notebook that makes its own run folder (``tempfile.mkdtemp``) registers its removal
    for when the kernel ends, so running it by hand leaves nothing in /tmp."""
    import nbformat
    for name in NOTEBOOKS:
        code = "\n".join(c.source for c in nbformat.read(NB_DIR / name, as_version=4).cells if c.cell_type == "code")
        made = re.findall(r"^\s*(\w+)(?: = |\.append\()tempfile\.mkdtemp\(", code, re.M)
        removed = re.findall(r"atexit\.register\(shutil\.rmtree, (\w+)", code)
        assert sorted(made) == sorted(removed), f"{name}: made {made}, removed at exit {removed}"


def test_notebooks_exist_with_cleared_outputs():
    import nbformat
    assert {"quickstart.ipynb", "single_joint.ipynb", "joint6.ipynb", "muscle8.ipynb", "phase4_balance.ipynb",
            "population.ipynb"} <= set(NOTEBOOKS)
    for name in NOTEBOOKS:
        nb = nbformat.read(NB_DIR / name, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert all(not c.outputs and c.execution_count is None for c in code), f"{name}: clear its outputs"
        private = re.findall(r"^\s*(?:from|import)\s+mjxgait\.\w+", "\n".join(c.source for c in code), re.M)
        assert not private, f"{name}: imports {private}; use the public API (from mjxgait import ...)"
