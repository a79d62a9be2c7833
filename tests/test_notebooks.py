"""The notebooks run top to bottom on tiny settings (nbclient), using only the public API."""
import os
from pathlib import Path

import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(p.name for p in NB_DIR.glob("*.ipynb")))
def test_notebook_executes(name, monkeypatch):
    import nbformat
    from nbclient import NotebookClient
    monkeypatch.setenv("MJXGAIT_NB_DURATION", "0.5")
    nb = nbformat.read(NB_DIR / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NB_DIR)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors


def test_notebooks_exist():
    assert (NB_DIR / "quickstart.ipynb").is_file()
