"""The README as a manual: it lists exactly the figures each command writes (against the code
that writes them and against a ``simulate`` run), its set-up commands are CI's, its links
resolve, and it carries no internal references."""
import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PKG = ROOT / "mjxgait"

#: the modules that write each command's figures (a figure file name written anywhere else in
#: the package fails test_every_figure_the_package_writes_is_listed until it is added here)
WRITERS = {
    "simulate": ("output/report.py", "output/plots_gait.py"),
    "sweep": ("cli/api/sweep.py",),
    "sensitivity": ("cli/api/sensitivity.py",),
    "thesis": ("output/thesis_report.py",),
}


def readme_figures() -> dict[str, tuple[set, set]]:
    """{command: (figures always written, figures written where they apply)} of the README's
    figures table."""
    m = re.search(r"<!-- figures:begin -->\n(.*?)\n<!-- figures:end -->", README, re.S)
    assert m, "README: no <!-- figures:begin --> ... <!-- figures:end --> table"
    out = {}
    for line in m.group(1).splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        assert len(cells) == 3, line
        cmd = re.fullmatch(r"`(\w+)`", cells[0]).group(1)
        out[cmd] = tuple(set(re.findall(r"`([\w/]+\.png)`", c)) for c in cells[1:])
    return out


def png_literals(path: Path) -> set[str]:
    """File names ``*.png`` written as string constants in a module (docstrings left out)."""
    tree = ast.parse(path.read_text())
    doc = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)}
    return {n.value for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in doc
            and re.fullmatch(r"[\w/]+\.png", n.value)}


def test_the_table_names_every_command():
    figs = readme_figures()
    assert set(figs) == {"sweep", "simulate", "export", "thesis", "sensitivity", "bench", "portfolio"}
    assert figs["export"] == figs["bench"] == figs["portfolio"] == (set(), set())


@pytest.mark.parametrize("command", sorted(WRITERS))
def test_readme_lists_the_figures_the_code_writes(command):
    always, where = readme_figures()[command]
    written = set().union(*(png_literals(PKG / f) for f in WRITERS[command]))
    assert always | where == written, (f"{command}: README lists {sorted(always | where)}, "
                                       f"the code writes {sorted(written)}")
    assert not always & where


def test_every_figure_the_package_writes_is_listed():
    mapped = {PKG / f for files in WRITERS.values() for f in files}
    stray = {str(p.relative_to(ROOT)): sorted(png_literals(p)) for p in PKG.rglob("*.py")
             if p not in mapped and png_literals(p)}
    assert not stray, f"figures written outside the modules of WRITERS (list them in the README): {stray}"


@pytest.mark.full_check   # a rollout compile (100 s on 2 cores); CI checks the table against the code above
def test_simulate_writes_exactly_the_listed_figures(tmp_path):
    """The same 0.3-s default run as tests/test_cli.py (one compiled program), with figures."""
    from mjxgait.cli import simulate
    always, where = readme_figures()["simulate"]
    out = tmp_path / "sim"
    assert simulate.main(["default", "--no-video", "--out", str(out),
                          "--set", "duration_s=0.3", "--set", "objective.skip_s=0.1"]) == 0
    written = {p.name for p in out.glob("*.png")}
    assert written == always, f"written {sorted(written)}, README (always) {sorted(always)}"
    s = json.loads((out / "summary.json").read_text())
    assert set(s["figures"].values()) == written           # openloop: no network, no sigma_s schedule


def test_setup_commands_are_cis():
    ci = (ROOT / ".ci" / "run").read_text()
    test_cmd = 'python -m pytest -q -n 2 --dist loadfile -m "not full_check"'
    assert test_cmd in ci
    assert f"\n.venv/bin/{test_cmd}\n" in README
    assert ('\npython3 -m venv .venv && .venv/bin/pip install -c constraints.txt -e ".[test]" '
            '&& .venv/bin/python -m mjxgait.sweep\n') in README


def test_links_and_pictures_resolve():
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README)
    assert targets
    missing = [t for t in targets if not t.startswith("http") and not (ROOT / t).exists()]
    assert not missing, missing
    anchors = re.findall(r"\]\(#([^)]+)\)", README)
    slugs = {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
             for h in re.findall(r"^#+ (.+)$", README, re.M)}
    assert set(anchors) <= slugs, set(anchors) - slugs


@pytest.mark.parametrize("pattern", [r"\bissues?\s*#?\d+", r"(?-i:\bSPEC\b)", r"shared folder",
                                     r"\b(first|second|third|fourth|fifth|sixth) pass\b",
                                     r"this session", r"\brefused\b", r"GPU machine"])
def test_no_internal_references(pattern):
    hits = re.findall(rf".{{0,40}}{pattern}.{{0,40}}", README, re.I)
    assert not hits, hits


def test_the_shipped_table_states_what_the_files_record():
    """The README's table of shipped files gives each file's recorded distance, the range of its
    10 jittered starts and the number of bands it claims and has near an edge (meta.check), and
    lists every shipped file; the retired files are named as such."""
    params = {p.stem: json.loads(p.read_text())["meta"]["check"]
              for p in (ROOT / "sweeps" / "params").glob("*.json")}
    table = README[README.index("| file | found by | distance (jittered) |"):]
    table = table[:table.index("\n\n")]
    rows = {re.match(r"\| `(\w+)` \|", r).group(1): r for r in table.splitlines()[2:]}
    assert set(rows) == set(params)
    for name, c in params.items():
        row = rows[name]
        lo, hi = c["jitter"]["distance_m"]
        if name == "balance":
            assert "no fall" in row and f"{c['distance_m']:.3f}" in row
            continue
        dist = f"{c['distance_m']:.2f} m"
        assert dist in row and f"({lo:.2f}–{hi:.2f})" in row, (name, dist, lo, hi, row)
        cells = [x.strip() for x in row.strip("|").split("|")]
        n, near = re.match(r"(\d+)(?: of 26 bands)? \((\d+)", cells[-1]).groups()
        assert int(n) == len(c["bands_pass"]) and int(near) == len(c["bands_near_edge"]), (name, row)
    retired = {p.stem for p in (ROOT / "sweeps" / "retired").glob("*.json")}
    assert retired and not retired & set(params)
    retired_text = README[README.index("Retired, as not one gait"):][:600]
    assert all(f"`{n}`" in retired_text for n in retired), retired_text
