"""scripts/: the product scripts run and rebuild what the package ships; the research scripts
are kept apart, under scripts/research/, each with a line in scripts/README.md."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "scripts"
H0918 = next((p for p in (REPO.parent / "shared" / "data" / "scone_H0918_params",
                          Path("/work/shared/data/scone_H0918_params")) if (p / "H0918.hfd").is_file()), None)
PRODUCT = sorted(p.name for p in SCRIPTS.glob("*.py"))
RESEARCH = sorted(str(p.relative_to(SCRIPTS)) for p in (SCRIPTS / "research").rglob("*")
                  if p.suffix in (".py", ".sh"))


def test_every_script_has_a_readme_line_in_its_section():
    text = (SCRIPTS / "README.md").read_text()
    product, research = text.split("## Research scripts")
    assert PRODUCT and RESEARCH
    for name in PRODUCT:
        assert f"`{name}" in product, f"scripts/README.md: no product line for {name}"
    for name in RESEARCH:
        assert f"`{name}" in research or f"`{name.split('/')[-1]}" in research, \
            f"scripts/README.md: no research line for {name}"
    # nothing but folders and the README besides the product scripts
    assert sorted(p.name for p in SCRIPTS.iterdir() if p.is_file()) == sorted(PRODUCT + ["README.md"])


@pytest.mark.parametrize("name", PRODUCT)
def test_product_script_help(name):
    """Every product script parses its options (``--help`` exits 0 and prints a usage line)."""
    r = subprocess.run([sys.executable, str(SCRIPTS / name), "--help"], capture_output=True, text=True,
                       timeout=120, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout


@pytest.mark.skipif(H0918 is None, reason="SCONE's H0918.hfd (shared data) absent")
@pytest.mark.parametrize("walk", [False, True])
def test_build_gait2d_rebuilds_the_shipped_models(walk, tmp_path):
    """scripts/build_gait2d.py regenerates models/gait2d.xml and gait2d_walk.xml byte for byte."""
    out = tmp_path / "m.xml"
    cmd = [sys.executable, str(SCRIPTS / "build_gait2d.py"), "--data", str(H0918), "--out", str(out)]
    r = subprocess.run(cmd + (["--walk"] if walk else []), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    shipped = REPO / "models" / ("gait2d_walk.xml" if walk else "gait2d.xml")
    assert out.read_bytes() == shipped.read_bytes()


def test_build_gait2d_missing_data_is_one_error_line(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPTS / "build_gait2d.py"), "--data", str(tmp_path),
                        "--out", str(tmp_path / "m.xml")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().startswith("error:") and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "m.xml").exists()
