"""Markdown tables of one or more ``scripts/research/gradient_study.py`` JSON results (e.g. a CPU run
and a GPU run), one section per file, for docs/gradients.md.

    python scripts/research/gradient_table.py cpu.json [gpu.json ...] > table.md

Per cell and estimator: cosine with the reference ES gradient (mean ± std over seeds),
relative spread of the gradient across seeds, the exact loss's improvement after the budget
(mean ± std; > 0 is better), and its cost per seed in rollouts, simulated seconds and wall
seconds (after compile), and the improvement per simulated second and per wall second.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

ORDER = ("fo", "fo_smooth", "fo_ms", "jvp", "es", "cma", "random")


def f(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if x != 0 and (abs(x) < 10 ** -nd or abs(x) >= 1e4):
        return f"{x:.{max(nd - 1, 1)}e}"
    return f"{x:.{nd}f}"


def rel_spread(e) -> float | None:
    """sqrt(mean_s ||g_s - mean g||^2) / ||mean g|| from the raw first gradients, in float64
    (the study's float32 value overflows where contact gradients reach 1e19 and more)."""
    g = np.asarray(e.get("g_first", []), np.float64)
    if g.ndim != 2 or not np.all(np.isfinite(g)):
        return None
    m = g.mean(0)
    n = np.linalg.norm(m)
    return float(np.sqrt(np.mean(np.sum((g - m) ** 2, 1))) / n) if n > 0 else None


def med_norm(e) -> float | None:
    g = np.asarray(e.get("g_first", []), np.float64)
    return float(np.median(np.linalg.norm(g, axis=1))) if g.ndim == 2 else None


def finite_gain(e) -> str:
    """Gain over the seeds whose first gradient was finite (a non-finite gradient is replaced
    by 0, so Adam does not move and that seed's gain is exactly 0): "mean ± sd (n)"."""
    if not e.get("nonfinite_first"):
        return "same"
    cos = np.asarray(e["cos"], np.float64)
    g = np.asarray(e["gain"], np.float64)[np.isfinite(cos)]
    if len(g) == 0:
        return "–"
    return f"{f(float(g.mean()), 4)} ± {f(float(g.std(ddof=1)) if len(g) > 1 else 0.0, 4)} (n={len(g)})"


def table(res: dict) -> str:
    s = res.get("settings", {})
    lines = [f"### {res.get('device', '?')}, jax {res.get('jax', '?')} "
             f"({res.get('cpu_count', '?')} host cores; {res.get('started', '')})", "",
             f"seeds {s.get('seeds')}, K {s.get('K')} rollouts per estimate, {s.get('steps')} Adam steps "
             f"(lr {s.get('lr')}) or CMA generations, sigma {s.get('sigma')} (z), reference: "
             f"{s.get('ref_pairs')} antithetic pairs", "",
             "| cell | n | estimator | cos vs ref (± sd) | rel. spread | median ‖g‖ | non-finite | gain (± sd) | gain, finite seeds | "
             "rollouts | sim s | wall s | gain / sim s | gain / wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in res["cells"]:
        if "error" in c:
            lines.append(f"| {c['name']} | | *failed: {c['error'][:80]}* | | | | | | | | | | | |")
            continue
        first = True
        for name in ORDER:
            e = c["estimators"].get(name)
            if e is None:
                continue
            cell = (f"{c['name']} (ref split-half cos {f(c['ref_half_cos'], 2)}; compile "
                    + ", ".join(f"{k} {v:.0f} s" for k, v in c["compile_s"].items()) + ")") if first else ""
            n = str(c["n_free"]) if first else ""
            first = False
            cos = f"{f(e['cos_mean'])} ± {f(e['cos_std'])}" if "cos_mean" in e else "–"
            nonf = f"{e['nonfinite_first']}/{c['seeds']}" if "nonfinite_first" in e else "–"
            lines.append(
                f"| {cell} | {n} | {name} | {cos} | {f(rel_spread(e), 2)} | {f(med_norm(e), 2)} | {nonf} | "
                f"{f(e['gain_mean'], 4)} ± {f(e['gain_std'], 4)} | {finite_gain(e)} | {e['rollouts_per_seed']} | "
                f"{f(e['sim_s_per_seed'], 1)} | {f(e['wall_s_all_seeds'] / c['seeds'], 2)} | "
                f"{f(e['gain_per_sim_s'], 4)} | {f(e['gain_per_wall_s'], 4)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    paths = [Path(p) for p in (argv if argv is not None else sys.argv[1:])]
    if not paths:
        print(__doc__, file=sys.stderr)
        return 2
    print("\n".join(table(json.loads(p.read_text())) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
