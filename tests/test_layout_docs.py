"""The README's layout table names every folder, docs/layout.md every module (in its layer's
rows); the 400-line limit is tests/test_package.py's."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "mjxgait"
LAYERS = ["core", "body", "spinal", "analysis", "search", "scenario", "output", "benchmarks", "cli"]


def _package_dirs() -> set[str]:
    return {f"mjxgait/{p.relative_to(PKG)}/" for p in PKG.rglob("*")
            if p.is_dir() and p.name not in ("__pycache__", "_assets") and "__pycache__" not in p.parts}


def _top_dirs() -> set[str]:
    """Top-level folders git tracks (a clean clone's folders)."""
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    return {f.split("/")[0] + "/" for f in files if "/" in f and not f.startswith((".", "mjxgait/"))}


def test_readme_layout_table_is_the_folders():
    text = (REPO / "README.md").read_text()
    section = text[text.index("### Layout"):text.index("### Data and licences")]
    rows = set(re.findall(r"^\| `([^`]+/)` \|", section, re.M))
    want = _package_dirs() | _top_dirs()
    assert rows == want, f"missing: {sorted(want - rows)}; not folders: {sorted(rows - want)}"


def test_layout_md_names_every_module_in_its_layer():
    text = (REPO / "docs" / "layout.md").read_text()
    rows, layer = {}, None
    for line in text.splitlines():
        m = re.match(r"^\|\s*(?:`(\w+)`)?\s*\|(.*)", line)
        if not m or m.group(2).startswith("---"):
            continue
        layer = m.group(1) or layer
        rows[layer] = rows.get(layer, "") + line.split("|")[2]
    missing = []
    for f in PKG.rglob("*.py"):
        parts = f.relative_to(PKG).with_suffix("").parts
        if len(parts) < 2 or parts[-1] == "__init__" or parts[0] not in LAYERS:
            continue
        names = re.findall(r"`([^`]+)`", rows.get(parts[0], ""))
        leaf, sub = parts[-1], "/".join(parts[1:])
        in_sub = len(parts) > 2 and f"{parts[1]}/" in rows.get(parts[0], "") and leaf in names
        if not (leaf in names and len(parts) == 2 or sub in names or in_sub):
            missing.append(".".join(parts))
    assert not missing, f"docs/layout.md does not list: {sorted(missing)}"
