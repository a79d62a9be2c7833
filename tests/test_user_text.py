"""The words a user reads: ``--list`` and ``--help`` cite no internal issue numbers or the
SPEC, the names of code objects in the config headers exist, the README's API example says
what its calls write, the README and pyproject.toml give one size for the OpenSim wheel, and
the glossary defines the README's own words and is linked from it."""
import ast
import importlib
import re
from pathlib import Path

import pytest

from mjxgait.cli import bench, export, portfolio, sensitivity, simulate, sweep, thesis
from mjxgait.scenario.config import SWEEPS_DIR

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
INTERNAL = re.compile(r"\bissues?\s*#?\d+|(?-i:\bSPEC\b)|\(pop,\)", re.I)
CLIS = (bench, export, portfolio, sensitivity, simulate, sweep, thesis)


def _headers() -> dict[str, str]:
    """{config: the comment block at the top of its file}."""
    out = {}
    for f in sorted(SWEEPS_DIR.glob("*.toml")):
        lines = []
        for line in f.read_text().splitlines():
            if not line.startswith("#"):
                break
            lines.append(line.lstrip("#").strip())
        out[f.stem] = " ".join(lines)
    return out


def test_list_and_help_cite_no_internal_references(capsys):
    assert simulate.main(["--list"]) == 0
    text = capsys.readouterr().out
    for cli in CLIS:
        text += cli._parser().format_help()
    assert not INTERNAL.findall(text), INTERNAL.findall(text)
    headers = _headers()                      # the whole header, not only --list's first sentence
    bad = {k: INTERNAL.findall(v) for k, v in headers.items() if INTERNAL.findall(v)}
    assert not bad, bad


def test_code_objects_named_in_the_config_headers_exist():
    named = {n for v in _headers().values() for n in re.findall(r"\bmjxgait(?:\.\w+)+", v)}
    assert "mjxgait.scenario.config.DEFAULTS" in named
    for name in sorted(named):
        parts = name.split(".")
        for i in range(len(parts), 0, -1):                # the longest importable module, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ImportError:
                continue
            for attr in parts[i:]:
                assert hasattr(obj, attr), f"{name}: {'.'.join(parts[:i])} has no {attr}"
                obj = getattr(obj, attr)
            break
        else:
            pytest.fail(f"{name} does not import")


def test_the_readme_api_example_says_what_each_call_writes():
    block = re.search(r"```python\nimport mjxgait\n\n(.*?)```", README, re.S).group(1)
    calls = 0
    for line in block.splitlines():
        code, _, comment = line.partition("#")
        if "mjxgait.run_" not in code:
            continue
        call = ast.parse(code.strip()).body[0].value          # `r = mjxgait.run_x(...)` or a bare call
        out = next((k.value for k in call.keywords if k.arg == "out"), call.args[1] if len(call.args) > 1 else None)
        out = None if out is None else ast.literal_eval(out)
        if out is None:
            assert "writes" not in comment, line
        else:
            assert "no files" not in comment and out in comment, line
        calls += 1
    assert calls >= 3


def test_one_size_for_the_opensim_wheel():
    pyproject = (ROOT / "pyproject.toml").read_text()
    readme_mb = re.findall(r"(\d+) MB wheel", README)
    pyproject_mb = re.findall(r"opensim:.*?wheel ~?(\d+) MB", pyproject, re.S)
    assert readme_mb and readme_mb == pyproject_mb * len(readme_mb), (readme_mb, pyproject_mb)


def test_the_glossary_defines_the_readmes_words_and_is_linked():
    glossary = (ROOT / "docs" / "glossary.md").read_text()
    entries = re.findall(r"^\*\*(.+?)\.\*\*", glossary, re.M)
    for word in ("bands", "chatter-proof", "C peer", "staged-vs-full"):
        assert word in README, word
        assert any(word.lower() in e.lower() for e in entries), (word, entries)
    assert README.index("(docs/glossary.md)") < README.index("staged-vs-full") + 200
    for ref in re.findall(r"`((?:mjxgait|tests)/[\w/]+\.py)`", glossary):   # the files it cites exist
        assert (ROOT / ref).is_file(), ref
    assert "BANDS" in glossary
    from mjxgait.analysis.gait.summary import BANDS
    assert f"There are {len(BANDS)} bands plus `no_fall`, {len(BANDS) + 1} in" in glossary
