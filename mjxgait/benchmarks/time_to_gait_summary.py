"""The pure part of :mod:`mjxgait.benchmarks.time_to_gait` (tested without a rollout): the 20
core bands of issue 26, the band count of one check, time to k bands, the summary over runs
and its markdown table, and the JSON cleaning."""
from __future__ import annotations

import math

import numpy as np

#: the 20 bands of issue 26 (the first gait acceptance): 19 measures + no fall
N_CORE = 20


def core_band_names() -> tuple[str, ...]:
    from mjxgait.analysis.gait.summary import CORE_BANDS
    return (*CORE_BANDS, "no_fall")


def count_core_bands(acceptance: dict, names=None) -> dict:
    """``acceptance`` (:func:`mjxgait.analysis.gait.summary.acceptance` output) -> {"n": bands
    of ``names`` (default the 20 core bands) that pass, "passed": [...], "failed": [...]}; a
    band missing from the dict fails."""
    names = core_band_names() if names is None else tuple(names)
    passed = [k for k in names if isinstance(acceptance.get(k), dict) and acceptance[k].get("pass")]
    return {"n": len(passed), "passed": passed, "failed": [k for k in names if k not in passed]}


def time_to_k(checks: list[dict], kmax: int = N_CORE) -> dict[str, dict | None]:
    """{str(k): {"generation", "wall_s"} of the first check with ``bands >= k``, or None} for
    k = 0 .. kmax; checks in order, each with ``generation``, ``wall_s`` and ``bands``."""
    out: dict[str, dict | None] = {}
    for k in range(kmax + 1):
        hit = next((c for c in checks if c.get("bands") is not None and c["bands"] >= k), None)
        out[str(k)] = None if hit is None else {"generation": hit["generation"], "wall_s": hit["wall_s"]}
    return out


def _median(xs):
    xs = [x for x in xs if x is not None]
    return float(np.median(xs)) if xs else None


def summarise(runs: list[dict], need: int) -> dict:
    """Per method: runs, runs reaching ``need`` bands, their wall times and generations to it
    (median), the best band count of every run; ``common_k`` (the highest k that every
    finished run reached) and the median wall time to it per method; ``mf_speedup`` (plain
    / multi-fidelity median wall time to the gait, only when every run of both reached it)
    and ``mf_speedup_common_k``."""
    ok = [r for r in runs if "error" not in r]
    out: dict = {"bands_needed": need, "methods": {}}
    for m in sorted({r["method"] for r in ok}):
        rs = [r for r in ok if r["method"] == m]
        hit = [r for r in rs if r.get("reached")]
        out["methods"][m] = {
            "runs": len(rs), "reached": len(hit), "seeds": [r["seed"] for r in rs],
            "wall_s_to_gait": [r.get("wall_s_to_gait") for r in rs],
            "generations_to_gait": [r.get("generation_to_gait") for r in rs],
            "wall_s_to_gait_median": _median([r["wall_s_to_gait"] for r in hit]) if len(hit) == len(rs) else None,
            "generations_to_gait_median": _median([r["generation_to_gait"] for r in hit]) if len(hit) == len(rs) else None,
            "best_bands": [r.get("best_bands") for r in rs],
            "wall_s_run": [r.get("wall_s") for r in rs],
            "generation_s_median": _median([r.get("generation_s_median") for r in rs]),
        }
    best = [r.get("best_bands") for r in ok]
    common = min(best) if best and all(b is not None for b in best) else None
    out["common_k"] = common
    ms = out["methods"]
    if common is not None:
        for m, d in ms.items():
            d["wall_s_to_common_k_median"] = _median(
                [(r.get("time_to_k", {}).get(str(common)) or {}).get("wall_s") for r in ok if r["method"] == m])
    a, b = ms.get("mf"), ms.get("cma")
    out["mf_speedup"] = (b["wall_s_to_gait_median"] / a["wall_s_to_gait_median"]
                         if a and b and a["wall_s_to_gait_median"] and b["wall_s_to_gait_median"] else None)
    out["mf_speedup_common_k"] = (b["wall_s_to_common_k_median"] / a["wall_s_to_common_k_median"]
                                  if a and b and common is not None and a.get("wall_s_to_common_k_median")
                                  and b.get("wall_s_to_common_k_median") else None)
    return out


def markdown(result: dict) -> str:
    """A table of the runs (one row each) and the summary line, for docs/performance.md."""
    info, s = result.get("info", {}), result.get("summary", {})
    need = s.get("bands_needed", info.get("bands_needed"))
    lines = [f"time to >= {need} of {N_CORE} core bands, {info.get('config')} from the controller defaults, "
             f"population {info.get('population')}, device {info.get('device_kind')} ({info.get('platform')}), "
             f"check every {info.get('check_every')} generations on {info.get('check_device')}", "",
             "| method | seed | reached | generations to gait | wall s to gait | best bands | generations run | "
             "wall s run | first generation s | later generation s (median) | sim s / generation | stop |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda x, nd=1: "–" if x is None else (f"{x:.{nd}f}" if isinstance(x, float) else str(x))  # noqa: E731
    for r in result.get("runs", []):
        if "error" in r:
            lines.append(f"| {r['method']} | {r['seed']} | *failed: {r['error'][:60]}* | | | | | | | | | |")
            continue
        lines.append(f"| {r['method']} | {r['seed']} | {'yes' if r.get('reached') else 'no'} | "
                     f"{f(r.get('generation_to_gait'))} | {f(r.get('wall_s_to_gait'))} | {f(r.get('best_bands'))} | "
                     f"{f(r.get('generations'))} | {f(r.get('wall_s'))} | {f(r.get('first_generation_s'))} | "
                     f"{f(r.get('generation_s_median'), 2)} | {f(r.get('sim_s_per_generation'), 0)} | "
                     f"{r.get('stop_reason')} |")
    lines += ["", f"common k (every run reached it): {s.get('common_k')}; multi-fidelity speed-up to the gait: "
              f"{f(s.get('mf_speedup'), 2)}; at common k: {f(s.get('mf_speedup_common_k'), 2)}"]
    return "\n".join(lines) + "\n"



def finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def clean_json(x):
    """JSON-ready copy: numpy scalars to Python, NaN / inf to None."""
    if isinstance(x, dict):
        return {str(k): clean_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean_json(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x
