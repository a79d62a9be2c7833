"""docs/extending.md: a controller, a muscle model and an objective term are each one new
module plus one registration line. The code blocks of that page are applied to a copy of
the package, the registry diffs are counted, and the copy is run in a fresh process."""
from __future__ import annotations

import ast
import difflib
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "extending.md"
#: registry file -> the registry dict's name
TABLES = {"mjxgait/spinal/registry.py": "REGISTRY", "mjxgait/body/muscle.py": "MUSCLE_MODELS",
          "mjxgait/analysis/objectives.py": "TERMS"}


def blocks():
    """{("path"|"registry", file): code} of the page's ```python path=... / registry=...``` blocks."""
    out = {}
    for kind, where, code in re.findall(r"```python (path|registry)=(\S+)\n(.*?)```", DOC.read_text(), re.S):
        out[(kind, where)] = code
    return out


def add_entry(src: str, table: str, line: str) -> str:
    """``src`` with ``line`` added as the last entry of the dict literal ``table``."""
    for node in ast.parse(src).body:
        target = node.target if isinstance(node, ast.AnnAssign) else getattr(node, "targets", [None])[0]
        if getattr(target, "id", None) == table:
            lines = src.splitlines(keepends=True)
            end = node.value.end_lineno - 1                       # the closing "}" line
            assert lines[end].strip() == "}", f"{table}: the closing brace is not on its own line"
            return "".join(lines[:end] + [line] + lines[end:])
    raise AssertionError(f"no {table} dict literal")


@pytest.fixture(scope="module")
def extended(tmp_path_factory):
    """A copy of mjxgait/, models/ and sweeps/ with the page's modules and lines added; the
    unified diff of each registry file against the original."""
    root = tmp_path_factory.mktemp("extended")
    for d in ("mjxgait", "models", "sweeps"):
        shutil.copytree(REPO / d, root / d, ignore=shutil.ignore_patterns("__pycache__", "_assets"))
    b = blocks()
    diffs = {}
    for (kind, where), code in b.items():
        if kind == "path":
            assert not (root / where).exists(), f"{where} exists already"
            (root / where).write_text(code)
        else:
            old = (root / where).read_text()
            new = add_entry(old, TABLES[where], code)
            (root / where).write_text(new)
            diffs[where] = [d for d in difflib.unified_diff(old.splitlines(), new.splitlines(), lineterm="", n=0)
                            if not d.startswith(("---", "+++", "@@"))]
    return root, b, diffs


def test_the_page_has_three_modules_and_three_lines(extended):
    _, b, diffs = extended
    assert sorted(w for k, w in b if k == "path") == ["mjxgait/analysis/knee_term.py", "mjxgait/body/muscle_rigid_dg.py",
                                                      "mjxgait/spinal/tonic.py"]
    assert sorted(diffs) == sorted(TABLES)
    for where, d in diffs.items():
        assert len(d) == 1 and d[0].startswith("+"), f"{where}: {d}"     # one line added, none changed
    for (kind, where), code in b.items():               # the page's diff-size table
        if kind == "path":
            n = len(code.splitlines())
            assert f"`{where.split('/', 1)[1]}`, {n} lines" in DOC.read_text(), (where, n)


def test_the_extended_package_runs(extended):
    root, _, _ = extended
    script = textwrap.dedent(f"""
        import numpy as np, jax.numpy as jnp
        from types import SimpleNamespace
        import mjxgait
        assert mjxgait.__file__.startswith({str(root)!r}), mjxgait.__file__
        from mjxgait.scenario.config import load_config
        from mjxgait.core.types import MUSCLES_PER_LEG
        cfg = load_config(None, ["controller.arch=tonic", "muscle.model=rigid_dg",
                                 "objective.weights.stance_knee=0.5"])
        assert (cfg.controller.arch, cfg.muscle.model) == ("tonic", "rigid_dg")

        # the controller: its parameters read by name, both legs alike
        c = mjxgait.make_controller("tonic", dt=0.01)
        p = np.asarray(c.spec.defaults()).copy()
        p[c.spec.index("tonic.soleus")] = 0.3
        _, u, _ = c.step(jnp.asarray(p), c.init(p), None, 0.0)
        want = np.full(18, 0.05); k = MUSCLES_PER_LEG.index("soleus"); want[[k, k + 9]] = 0.3
        np.testing.assert_allclose(np.asarray(u), want, rtol=1e-6)

        # the muscle model: at l_MT = l_slack + l_opt cos(alpha_0) the fibre is at l_opt, and
        # the isometric tension is cos(alpha_0) (a + f_PE(1)) F_max
        from mjxgait.body import muscle as msl
        m = msl.make_muscle_model("rigid_dg")
        P = msl.MuscleParams(*(jnp.asarray(v) for v in ([1000.0, 2000.0], [0.1, 0.05], [0.2, 0.25],
                                                       [0.1, 0.3], [10.0, 10.0], [0.049, 0.049], [0.01, 0.01])))
        lmt = P.lslack + P.lopt * jnp.cos(P.alpha0)
        lm = m.init(P, lmt, 1.0)
        np.testing.assert_allclose(np.asarray(lm), np.asarray(P.lopt), rtol=1e-5)
        l1, out = m.step(P, lm, lmt, 0.7, 0.001)
        f = np.cos([0.1, 0.3]) * (0.7 + float(msl.passive_force_length(1.0))) * np.array([1000.0, 2000.0])
        np.testing.assert_allclose(np.asarray(out.tendon_force), f, rtol=1e-4)

        # the term: -mean |knee_r| over the loaded, scored samples
        from mjxgait.analysis import objectives as O
        from mjxgait.core.resolve import resolve
        knee = np.array([[-0.1, -0.2, -0.3, -0.4], [-0.5, -0.5, -0.5, -0.5]])
        heel = np.array([[0.5, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, 0.0]])
        ja = np.zeros((2, 4, 6)); ja[..., 1] = knee
        traj = SimpleNamespace(joint_angle=jnp.asarray(ja), grf_heel=jnp.asarray(np.stack([heel, heel], -1)),
                               grf_toe=jnp.zeros((2, 4, 2)))
        x = SimpleNamespace(traj=traj, mask=jnp.asarray([[1.0, 1.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]]))
        v = resolve(O.TERMS["stance_knee"].fn)(x)
        np.testing.assert_allclose(np.asarray(v), [-0.1, 0.0], atol=1e-7)
        print("ok")
    """)
    env = {"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin", "JAX_PLATFORMS": "cpu", "HOME": str(root)}
    r = subprocess.run([sys.executable, "-c", script], cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-3000:]
