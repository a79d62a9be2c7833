"""``mjxgait.run_sensitivity``: ``python -m mjxgait.sensitivity`` as one call. The
derivative of each smooth gait measure w.r.t. each free controller parameter at one point
(:func:`mjxgait.scenario.sensitivity_problem.estimate`), as the document of
``sensitivity.json`` (:func:`document`) and, with an ``out`` folder, its files
(:func:`write`: sensitivity.json, top<K>.md, sensitivity.png)."""
from __future__ import annotations

import fnmatch
import json
import math
import os
import time
from pathlib import Path
from typing import Any, NamedTuple

from mjxgait.cli.common import params_point, resolve_config, use_compile_cache

UNITS = {
    "derivative": "measure unit / parameter unit",
    "normalized": "measure unit per parameter range: d measure / d(param / (upper - lower))",
    "sigma": "fraction of each parameter's range (upper - lower)",
    "horizon_s": "s (simulated)", "skip_s": "s", "wall_s": "s (wall clock)",
    "value": "the measure's unit (see measures)",
    "se": "standard error of the mean derivative (fwd: over seeds; es: over all pair terms)",
    "std": "standard deviation of the seed estimates",
}


class SensitivityResult(NamedTuple):
    """``doc``: sensitivity.json's content (``sensitivity``: the map, ``top``: the most
    influential parameters per measure, ``estimator``, ``notes``); ``estimate``: the raw
    :class:`~mjxgait.analysis.sensitivity.Sensitivity`; ``estimator``: "fwd" or "es";
    ``theta (n_free,)``: the point; ``wrt``: the differentiated parameter names; ``out``: the
    output folder or None."""

    doc: dict
    estimate: Any
    estimator: str
    theta: Any
    wrt: tuple
    out: Path | None


def check_settings(*, estimator: str = "auto", seeds: int = 4, pairs: int = 16, batch: int = 32,
                   sigma: float | None = None, fd_step: float = 0.004, top: int = 10) -> None:
    """ConfigError for settings that cannot give an error bar (checked before jax is imported)."""
    from mjxgait.core.errors import ConfigError
    if seeds < 2:
        raise ConfigError(f"--seeds must be >= 2 (the error bar is the spread over seeds), got {seeds}")
    for name, v in (("--pairs", pairs), ("--top", top), ("--batch", batch)):
        if v < 1:
            raise ConfigError(f"{name} must be >= 1, got {v}")
    if sigma is not None and not (math.isfinite(sigma) and 0.0 <= sigma <= 0.25):
        raise ConfigError(f"--sigma must be in [0, 0.25] (fraction of the range), got {sigma}")
    if sigma == 0.0 and estimator == "es":
        raise ConfigError("--sigma 0 is not possible with --estimator es (it needs a smoothing width)")
    if not (math.isfinite(fd_step) and 0.0 < fd_step <= 0.25):
        raise ConfigError(f"--fd-step must be in (0, 0.25], got {fd_step}")


def run_sensitivity(config, out=None, *, params=None, strict: bool = False, measures=None, wrt=(),
                    fd_check=(), estimator: str = "auto", seeds: int = 4, pairs: int = 16, batch: int = 32,
                    sigma: float | None = None, fd_step: float = 0.004, top: int = 10, figures: bool = True,
                    sets=(), progress: bool = True, say=None, cache: bool = True, **over) -> SensitivityResult:
    """Sensitivity map of ``config`` (a Config, name or TOML path; ``sets`` / ``over`` as in
    :func:`mjxgait.cli.api.sweep.run_sweep`) at the point ``params`` (default the config's
    shipped parameters, else the controller defaults). ``measures``: names (default all the
    controller has); ``wrt`` / ``fd_check``: free-parameter names or globs (comma lists
    allowed; default all / none); ``estimator`` "auto" | "fwd" | "es", ``seeds``, ``pairs``,
    ``batch``, ``sigma``, ``fd_step``: :class:`~mjxgait.scenario.sensitivity_problem.
    SensitivitySettings`; ``top``: parameters listed per measure. ``out``: write the files
    there (None: none); ``figures``: the heat map. ``cache``: compile through the persistent
    compilation cache the commands use (:func:`mjxgait.cli.common.use_compile_cache`:
    ``~/.cache/mjxgait/jax``, or the folder you set in ``JAX_COMPILATION_CACHE_DIR`` / jax's
    ``jax_compilation_cache_dir``), so what one run compiled the next one reuses; False
    changes no process setting (a cache you set up yourself is still used).
    Raises ConfigError."""
    if cache:
        use_compile_cache()
    from mjxgait.core.errors import ConfigError
    from mjxgait.cli.progress import Progress
    from mjxgait.scenario.sensitivity_problem import SensitivitySettings, build_problem, estimate
    check_settings(estimator=estimator, seeds=seeds, pairs=pairs, batch=batch, sigma=sigma, fd_step=fd_step,
                   top=top)
    st = SensitivitySettings(estimator, seeds, pairs, batch, sigma, fd_step)
    cfg = resolve_config(config, sets, over)
    say = say or Progress(quiet=not progress)
    pb = build_problem(cfg, split_names([measures] if isinstance(measures, str) else measures)
                       if measures is not None else None)
    names = pb.names
    theta, source = params_point(pb.ex.spec, pb.ex.shipped_params_path(),
                                 None if params is None else Path(params), strict=strict)
    lifted_from = {d["param"]: float(theta[names.index(d["param"])]) for d in pb.lifted.values()}
    theta = pb.point(theta)
    wrt = [wrt] if isinstance(wrt, str) else list(wrt)
    fd_check = [fd_check] if isinstance(fd_check, str) else list(fd_check)
    idx = match_names(split_names(wrt), names, "--wrt") if wrt else list(range(len(names)))
    idx = [i for i in idx if names[i] not in pb.inert]
    if not idx:
        raise ConfigError("no parameter left to differentiate (--wrt selects only inert ones)")
    fd_idx = match_names(split_names(fd_check), names, "--fd-check") if fd_check else []
    for n in pb.inert:
        say(f"{n} is overridden by the mlr.schedules.sigma_s schedule: left out (derivative 0 by construction)")
    for k, d in pb.lifted.items():
        say(f"{k} = {d['value']:g} is held by the config: differentiating w.r.t. it as parameter {d['param']}"
            + (f" (the point's own {d['param']} = {lifted_from[d['param']]:g} was inert and is replaced)"
               if abs(lifted_from[d["param"]] - d["value"]) > 1e-6 else ""))
    say(f"{cfg.name}: {cfg.controller.arch} controller, point from {source}, {len(idx)} of {len(names)} "
        f"free parameters x {len(pb.measures)} measures, {cfg.duration_s:g}-s horizon -> "
        f"{out if out is not None else '(no output folder)'}")
    t0 = time.perf_counter()
    res, est, reason = estimate(pb, theta, idx, fd_idx, st, say)
    doc = document(pb, theta, idx, fd_idx, res, est, reason, st, estimator, top, source, time.perf_counter() - t0)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write(out, doc, pb, top, figures)
    return SensitivityResult(doc, res, est, theta, tuple(names[i] for i in idx), out)


def split_names(items) -> list[str]:
    return [p.strip() for it in items for p in it.split(",") if p.strip()]


def match_names(patterns, names, what: str) -> list[int]:
    from mjxgait.core.errors import ConfigError
    picked = set()
    for p in patterns:
        hit = [i for i, n in enumerate(names) if fnmatch.fnmatchcase(n, p)]
        if not hit:
            groups = sorted({n.split(".")[0] + ".*" for n in names})
            raise ConfigError(f"{what} {p!r} matches no free parameter; groups: {', '.join(groups)}")
        picked.update(hit)
    return sorted(picked)


def _device() -> str:
    import jax
    d = jax.devices()[0]
    if d.platform == "cpu":
        return f"cpu ({os.cpu_count()} cores)"
    return f"{d.platform} ({getattr(d, 'device_kind', '?')})"


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _grid(a):
    import numpy as np
    return [[_f(v) for v in row] for row in np.asarray(a)]


def _top_markdown(cfg_name, est, measures, units, top) -> str:
    lines = [f"# Most influential parameters per measure: {cfg_name}", "",
             f"Estimator {est}. normalized = d measure / d(param / range) (the measure's change "
             "across the parameter's whole range, linearised), +- standard error; '~0' marks a "
             "value not different from 0 (two-sided Student t, 95 %).", ""]
    for m, u in zip(measures, units):
        lines += [f"## {m} [{u}]", "", "| rank | parameter | normalized | derivative [unit / param unit] |",
                  "|---:|---|---:|---:|"]
        for k, t in enumerate(top[m], 1):
            sig = "" if t["significant"] else " ~0"
            lines.append(f"| {k} | {t['param']} | {_num(t['normalized'])} +- {_num(t['normalized_se'])}{sig} "
                         f"| {_num(t['derivative'])} +- {_num(t['derivative_se'])} |")
        lines.append("")
    return "\n".join(lines)


def _num(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def document(pb, theta, wrt, fd_idx, res, est, reason, st, requested: str, top_k: int, source: str,
             wall: float) -> dict:
    """Everything of ``sensitivity.json`` (measures only: the diagnostic columns of
    :meth:`Problem.evaluate` stay out of the map; they are reported by name)."""
    import numpy as np
    from mjxgait.analysis import sensitivity as sens
    from mjxgait.analysis.smooth_measures import MEASURES
    from mjxgait.cli.provenance import provenance
    cfg, names, spec, scale = pb.ex.cfg, pb.names, pb.ex.spec, pb.ranges
    M, value, diag = len(pb.measures), res.value, pb.diagnostics(res.value)
    contact, limits = bool(diag["peak_foot_load_bw"] > sens.CONTACT_THRESHOLD_BW), diag["limit_fraction"]
    rows = [names[i] for i in wrt]
    # a derivative is reported only with an error bar: at least two seeds with a finite estimate
    two = res.n_ok[:, :M] >= 2
    mean, se, std = (np.where(two, a[:, :M], np.nan) for a in (res.mean, res.se, res.std))
    sig = sens.significant(mean, se, res.dof[:, :M])
    rng = scale[wrt].astype(np.float64)
    nmean, nse = sens.normalized(mean, rng), sens.normalized(se, rng)
    top = {}
    for j, (m, lst) in enumerate(zip(pb.measures, sens.top_k(nmean, nse, rows, top_k))):
        top[m] = [dict(param=p, normalized=_f(v), normalized_se=_f(e),
                       derivative=_f(mean[rows.index(p), j]), derivative_se=_f(se[rows.index(p), j]),
                       significant=bool(sig[rows.index(p), j]))
                  for p, v, e in lst]
    notes = []
    nonfinite = [m for j, m in enumerate(pb.measures) if not np.all(two[:, j])]
    if nonfinite:
        why = ("the forward tangent overflowed (through ground contact); use --estimator es for them"
               if est == "fwd" else "rollouts failed or the measure was undefined")
        notes.append(f"fewer than 2 seeds gave a finite derivative for some parameters of "
                     f"{', '.join(nonfinite)}: not reported (null); {why}")
    if (contact or limits > 0) and est == "fwd" and any(m != "rhythm_hz" for m in pb.measures):
        what = [w for w, on in (("ground contact", contact),
                                (f"joints on their limits ({100 * limits:.0f} % of samples)", limits > 0)) if on]
        notes.append(f"the nominal rollout has {' and '.join(what)}: forward-mode derivatives of body "
                     "measures pass through MJX constraints and describe roughness, not trend (see "
                     "choose_estimator); --estimator es smooths over it")
    fd = None
    if fd_idx:
        fdv = sens.fd_derivative(res.extra[:, :M], scale, fd_idx, st.fd_step)
        at = lambda a, i, j: _f(a[wrt.index(i), j]) if i in wrt else None  # noqa: E731
        fd = {names[i]: {m: dict(fd=_f(fdv[k, j]), estimate=at(mean, i, j), estimate_se=at(se, i, j),
                                 at_point=at(res.at_point, i, j))
                         for j, m in enumerate(pb.measures)}
              for k, i in enumerate(fd_idx)}
    cpgs = getattr(pb.ex.ctrl, "cpg_names", ())
    doc = {
        "config": cfg.name, "params_source": source,
        "point": {n: float(v) for n, v in zip(names, theta)},
        "lifted": pb.lifted, "inert": list(pb.inert),
        "parameters": [dict(name=names[i], value=float(theta[i]), lower=float(spec.lower()[i]),
                            upper=float(spec.upper()[i]), range=float(scale[i]), group=sens.group_of(names[i]),
                            kind=sens.group_kind(sens.group_of(names[i]), cpgs)) for i in wrt],
        "measures": [dict(name=m, unit=MEASURES[m][0], description=MEASURES[m][1], value=_f(value[j]))
                     for j, m in enumerate(pb.measures)],
        "estimator": dict(name=est, requested=requested, reason=reason, sigma=res.sigma,
                          pairs=res.pairs, seeds=st.seeds, evaluations=res.evaluations),
        "ground_contact": contact, "peak_foot_load_bw": _f(diag["peak_foot_load_bw"]), "joint_limit_fraction": limits,
        "horizon_s": cfg.duration_s, "skip_s": cfg.objective.skip_s, "device": _device(), "wall_s": wall,
        "sensitivity": dict(rows=rows, cols=list(pb.measures), mean=_grid(mean), std=_grid(std), se=_grid(se),
                            n_ok=np.asarray(res.n_ok[:, :M]).tolist(), dof=np.asarray(res.dof[:, :M]).tolist(),
                            significant=sig.tolist(), normalized_mean=_grid(nmean), normalized_se=_grid(nse),
                            at_point=_grid(res.at_point[:, :M]),
                            per_seed=[_grid(x) for x in res.per_seed[:, :, :M]]),
        "top": top, "fd_check": fd, "fd_step": st.fd_step if fd_idx else None, "notes": notes,
        **provenance(cfg.seed),
    }
    doc["units"] = {**UNITS, **{m: MEASURES[m][0] for m in pb.measures}}
    return doc


def write(out: Path, doc: dict, pb, top_k: int = 10, figures: bool = True) -> None:
    """sensitivity.json, top<K>.md (K = ``top_k``) and (``figures``) the heat map sensitivity.png."""
    import numpy as np
    from mjxgait.analysis.smooth_measures import MEASURES
    (out / "sensitivity.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
    e, cfg = doc["estimator"], pb.ex.cfg
    units = [MEASURES[m][0] for m in pb.measures]
    (out / f"top{top_k}.md").write_text(_top_markdown(
        cfg.name, f"{e['name']} (sigma {e['sigma']:g}, {e['seeds']} seeds)", pb.measures, units, doc["top"]))
    if figures:
        from mjxgait.output.plots_sensitivity import heatmap
        s = doc["sensitivity"]
        nmean = np.array([[np.nan if v is None else v for v in r] for r in s["normalized_mean"]])
        heatmap(s["rows"], pb.measures, units, nmean, np.array(s["significant"]), out / "sensitivity.png",
                title=f"{cfg.name}: {e['name']}, sigma {e['sigma']:g} of range, {e['seeds']} seeds, "
                      f"{cfg.duration_s:g}-s horizon; dot: not different from 0 (t test, 95 %)",
                cpg_names=getattr(pb.ex.ctrl, "cpg_names", ()))
