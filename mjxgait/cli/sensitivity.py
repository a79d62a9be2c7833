"""``python -m mjxgait.sensitivity CONFIG [--params FILE] [--set key=value ...] [--out DIR] [--seeds N] [--estimator auto|fwd|es] ...``

Sensitivity map of one parameter set (default: the config's shipped parameters
``sweeps/params/<name>.json``, else the controller defaults, as ``simulate``): the
derivative of each smooth gait measure (:mod:`mjxgait.analysis.smooth_measures`) w.r.t.
each free controller parameter, with an error bar over seeds, in parameter units and
normalised by the parameter's range. Writes ``sensitivity.json``, the heat map
``sensitivity.png`` and the ten most influential parameters per measure (``top10.md``,
also in the JSON). Progress goes to stderr, a summary to stdout.
"""
from __future__ import annotations

import fnmatch
import json
import math
import os
import sys
import time
from pathlib import Path

from mjxgait.cli.common import (add_config_args, check_out_dir, check_params_file, list_or_require_config,
                                load_params, run_main, setup_jax_env)
from mjxgait.cli.console import make_parser

UNITS = {
    "derivative": "measure unit / parameter unit",
    "normalized": "measure unit per parameter range: d measure / d(param / (upper - lower))",
    "sigma": "fraction of each parameter's range (upper - lower)",
    "horizon_s": "s (simulated)", "skip_s": "s", "wall_s": "s (wall clock)",
    "value": "the measure's unit (see measures)",
    "se": "standard error of the mean derivative (fwd: over seeds; es: over all pair terms)",
    "std": "standard deviation of the seed estimates",
}


def _parser():
    ap = make_parser("sensitivity", __doc__)
    add_config_args(ap, config_required=True)
    ap.add_argument("--params", type=Path, default=None, help="named parameter JSON (the point)")
    ap.add_argument("--strict", action="store_true", help="a parameter file lacking a free parameter is an error")
    ap.add_argument("--estimator", choices=("auto", "fwd", "es"), default="auto",
                    help="fwd: forward mode (jvp) with Gaussian smoothing; es: antithetic ES "
                         "(zeroth order); auto: es when the nominal rollout touches the ground or a "
                         "joint limit, else fwd (fwd too when only rhythm_hz is asked for)")
    ap.add_argument("--seeds", type=int, default=4, help="independent estimates per derivative (>= 2; error bar)")
    ap.add_argument("--sigma", type=float, default=None,
                    help="smoothing width, fraction of each parameter's range (default fwd 0.005, es 0.02)")
    ap.add_argument("--pairs", type=int, default=16, help="es: antithetic pairs per seed")
    ap.add_argument("--wrt", action="append", default=[], metavar="PATTERN",
                    help="differentiate only w.r.t. these free parameters (name or glob, e.g. "
                         "'hip1.*', comma lists; repeatable; default all)")
    ap.add_argument("--measures", default=None, help="comma list of measures (default all)")
    ap.add_argument("--fd-check", action="append", default=[], metavar="PATTERN",
                    help="also central finite differences of the same simulator for these parameters")
    ap.add_argument("--fd-step", type=float, default=0.004, help="finite-difference step, fraction of the range")
    ap.add_argument("--top", type=int, default=10, help="parameters listed per measure")
    ap.add_argument("--batch", type=int, default=32, help="rollouts (es) or jvps (fwd) per compiled call")
    ap.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    ap.add_argument("--no-figures", action="store_true", help="skip the heat map sensitivity.png")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return ap


def _split(items) -> list[str]:
    return [p.strip() for it in items for p in it.split(",") if p.strip()]


def _match(patterns, names, what: str) -> list[int]:
    from mjxgait.core.errors import ConfigError
    picked = set()
    for p in patterns:
        hit = [i for i, n in enumerate(names) if fnmatch.fnmatchcase(n, p)]
        if not hit:
            groups = sorted({n.split(".")[0] + ".*" for n in names})
            raise ConfigError(f"{what} {p!r} matches no free parameter; groups: {', '.join(groups)}")
        picked.update(hit)
    return sorted(picked)


def _check_numbers(args) -> None:
    from mjxgait.core.errors import ConfigError
    if args.seeds < 2:
        raise ConfigError(f"--seeds must be >= 2 (the error bar is the spread over seeds), got {args.seeds}")
    for name, v in (("--pairs", args.pairs), ("--top", args.top), ("--batch", args.batch)):
        if v < 1:
            raise ConfigError(f"{name} must be >= 1, got {v}")
    if args.sigma is not None and not (math.isfinite(args.sigma) and 0.0 <= args.sigma <= 0.25):
        raise ConfigError(f"--sigma must be in [0, 0.25] (fraction of the range), got {args.sigma}")
    if args.sigma == 0.0 and args.estimator == "es":
        raise ConfigError("--sigma 0 is not possible with --estimator es (it needs a smoothing width)")
    if not (math.isfinite(args.fd_step) and 0.0 < args.fd_step <= 0.25):
        raise ConfigError(f"--fd-step must be in (0, 0.25], got {args.fd_step}")


def _check_point(value, M: int) -> None:
    from mjxgait.core.errors import ConfigError
    if value[M + 2] > 0:
        raise ConfigError("the rollout at this parameter set fails (non-finite state): no sensitivity there")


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


def _main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if list_or_require_config(ap, args):
        return 0
    from mjxgait.core.errors import ConfigError
    from mjxgait.scenario.config import load_config

    # every check that can fail comes before the first compile, those of the command line
    # before jax is imported; the output folder is made only when there is a result
    _check_numbers(args)
    cfg = load_config(args.config, args.overrides)
    check_params_file(args.params)
    out = args.out or Path("runs") / f"sensitivity-{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(out, allow_nonempty=args.force, hint="use --force to overwrite it, or another --out",
                  create=False)
    setup_jax_env()
    from mjxgait.core.runinfo import Progress, r4
    from mjxgait.scenario.sensitivity_problem import build_problem
    pb = build_problem(cfg, _split([args.measures]) if args.measures is not None else None)
    names, spec = pb.names, pb.ex.spec
    if args.params is not None:
        theta, source = load_params(spec, args.params, strict=args.strict), str(args.params)
    else:
        p = pb.ex.shipped_params_path()
        theta, source = ((load_params(spec, p, strict=args.strict), str(p)) if p.is_file()
                         else (spec.defaults(free_only=True), "controller defaults"))
    lifted_from = {d["param"]: float(theta[names.index(d["param"])]) for d in pb.lifted.values()}
    theta = pb.point(theta)
    wrt = _match(_split(args.wrt), names, "--wrt") if args.wrt else list(range(len(names)))
    wrt = [i for i in wrt if names[i] not in pb.inert]
    if not wrt:
        raise ConfigError("no parameter left to differentiate (--wrt selects only inert ones)")
    fd_idx = _match(_split(args.fd_check), names, "--fd-check") if args.fd_check else []

    say = Progress(args.quiet)
    for n in pb.inert:
        say(f"{n} is overridden by the mlr.schedules.sigma_s schedule: left out (derivative 0 by construction)")
    for k, d in pb.lifted.items():
        say(f"{k} = {d['value']:g} is held by the config: differentiating w.r.t. it as parameter {d['param']}"
            + (f" (the point's own {d['param']} = {lifted_from[d['param']]:g} was inert and is replaced)"
               if abs(lifted_from[d["param"]] - d["value"]) > 1e-6 else ""))
    say(f"{cfg.name}: {cfg.controller.arch} controller, point from {source}, {len(wrt)} of {len(names)} "
        f"free parameters x {len(pb.measures)} measures, {cfg.duration_s:g}-s horizon -> {out}")
    t0 = time.perf_counter()
    res, est, reason = _estimate(pb, theta, wrt, fd_idx, args, say)
    doc = _document(pb, theta, wrt, fd_idx, res, est, reason, args, source, time.perf_counter() - t0)
    out.mkdir(parents=True, exist_ok=True)
    _write(out, doc, pb, args)
    for n in doc["notes"]:
        print(f"warning: {n}", file=sys.stderr)
    print(f"{cfg.name}: {est} sensitivities of {len(pb.measures)} measures to {len(wrt)} parameters "
          f"({args.seeds} seeds, {r4(doc['wall_s'])} s) -> {out}/sensitivity.json")
    for m in pb.measures:
        t = doc["top"][m][0]
        print(f"  {m}: top {t['param']} {_num(t['normalized'])} +- {_num(t['normalized_se'])} per range")
    return 0


def _estimate(pb, theta, wrt, fd_idx, args, say):
    """Run the chosen estimator: (Sensitivity, estimator, reason). ``auto`` first rolls out
    the point (in the ES program's batch shape, so ES reuses that compile) and applies
    :func:`mjxgait.analysis.sensitivity.choose_estimator`."""
    import jax
    from mjxgait.analysis import sensitivity as sens
    from mjxgait.core.errors import ConfigError
    cfg, M, S, N = pb.ex.cfg, len(pb.measures), args.seeds, args.pairs
    fd_pts = sens.fd_points(theta, pb.ranges, fd_idx, args.fd_step) if fd_idx else None
    n_extra = 0 if fd_pts is None else len(fd_pts)
    key = jax.random.PRNGKey(cfg.seed)
    est, reason, value = args.estimator, "requested", None
    es_batch = min(args.batch, 2 * S * N + n_extra)
    if est == "auto" and "rhythm_hz" in pb.measures and M == 1:
        est, reason = sens.choose_estimator(body_measures=False, ground_contact=False)
        say(f"auto -> {est}: {reason}")
    elif est == "auto":
        with say.step("nominal rollout (contacts decide the estimator; compiling first)"):
            value = sens.map_batched(pb.evaluate_jit, theta[None], es_batch)[0]
        _check_point(value, M)
        est, reason = sens.choose_estimator(
            ground_contact=bool(value[M] > sens.CONTACT_THRESHOLD_BW), peak_load_bw=float(value[M]),
            limit_contact=bool(value[M + 1] > 0), limit_fraction=float(value[M + 1]))
        say(f"auto -> {est}: {reason}")
    sigma = sens.DEFAULT_SIGMA[est] if args.sigma is None else args.sigma
    if est == "es" and not sigma > 0:
        raise ConfigError("--sigma 0 is not possible with the es estimator")
    if est == "fwd":
        n_jvp = len(wrt) * (2 * S + 1 if sigma > 0 else 1) + n_extra
        with say.step(f"forward mode: {n_jvp} jvps of the {cfg.duration_s:g}-s rollout (compiling first)"):
            res = sens.fwd_sensitivity(pb.evaluate, theta, pb.ranges, wrt, sigma=sigma, seeds=S, key=key,
                                       batch=args.batch, extra_points=fd_pts)
    else:
        with say.step(f"ES: {2 * S * N + n_extra + (value is None)} rollouts of {cfg.duration_s:g} s"):
            res = sens.es_sensitivity(pb.evaluate_jit, theta, pb.ranges, wrt, sigma=sigma, pairs=N, seeds=S,
                                      key=key, batch=es_batch, extra_points=fd_pts, value=value)
    _check_point(res.value, M)
    return res, est, reason


def _document(pb, theta, wrt, fd_idx, res, est, reason, args, source, wall) -> dict:
    """Everything of ``sensitivity.json`` (measures only: the diagnostic columns of
    :meth:`Problem.evaluate` stay out of the map)."""
    import numpy as np
    from mjxgait.analysis import sensitivity as sens
    from mjxgait.analysis.smooth_measures import MEASURES
    from mjxgait.core.runinfo import provenance
    cfg, names, spec, scale = pb.ex.cfg, pb.names, pb.ex.spec, pb.ranges
    M, value = len(pb.measures), res.value
    contact, limits = bool(value[M] > sens.CONTACT_THRESHOLD_BW), float(value[M + 1])
    rows = [names[i] for i in wrt]
    # a derivative is reported only with an error bar: at least two seeds with a finite estimate
    two = res.n_ok[:, :M] >= 2
    mean, se, std = (np.where(two, a[:, :M], np.nan) for a in (res.mean, res.se, res.std))
    sig = sens.significant(mean, se, res.dof[:, :M])
    rng = scale[wrt].astype(np.float64)
    nmean, nse = sens.normalized(mean, rng), sens.normalized(se, rng)
    top = {}
    for j, (m, lst) in enumerate(zip(pb.measures, sens.top_k(nmean, nse, rows, args.top))):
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
        fdv = sens.fd_derivative(res.extra[:, :M], scale, fd_idx, args.fd_step)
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
        "estimator": dict(name=est, requested=args.estimator, reason=reason, sigma=res.sigma,
                          pairs=res.pairs, seeds=args.seeds, evaluations=res.evaluations),
        "ground_contact": contact, "peak_foot_load_bw": _f(value[M]), "joint_limit_fraction": limits,
        "horizon_s": cfg.duration_s, "skip_s": cfg.objective.skip_s, "device": _device(), "wall_s": wall,
        "sensitivity": dict(rows=rows, cols=list(pb.measures), mean=_grid(mean), std=_grid(std), se=_grid(se),
                            n_ok=np.asarray(res.n_ok[:, :M]).tolist(), dof=np.asarray(res.dof[:, :M]).tolist(),
                            significant=sig.tolist(), normalized_mean=_grid(nmean), normalized_se=_grid(nse),
                            at_point=_grid(res.at_point[:, :M]),
                            per_seed=[_grid(x) for x in res.per_seed[:, :, :M]]),
        "top": top, "fd_check": fd, "fd_step": args.fd_step if fd_idx else None, "notes": notes,
        **provenance(cfg.seed),
    }
    doc["units"] = {**UNITS, **{m: MEASURES[m][0] for m in pb.measures}}
    return doc


def _write(out: Path, doc: dict, pb, args) -> None:
    """sensitivity.json, top<K>.md and (unless --no-figures) the heat map sensitivity.png."""
    import numpy as np
    from mjxgait.analysis.smooth_measures import MEASURES
    (out / "sensitivity.json").write_text(json.dumps(doc, indent=1, allow_nan=False))
    e, cfg = doc["estimator"], pb.ex.cfg
    units = [MEASURES[m][0] for m in pb.measures]
    (out / f"top{args.top}.md").write_text(_top_markdown(
        cfg.name, f"{e['name']} (sigma {e['sigma']:g}, {e['seeds']} seeds)", pb.measures, units, doc["top"]))
    if not args.no_figures:
        from mjxgait.output.plots_sensitivity import heatmap
        s = doc["sensitivity"]
        nmean = np.array([[np.nan if v is None else v for v in r] for r in s["normalized_mean"]])
        heatmap(s["rows"], pb.measures, units, nmean, np.array(s["significant"]), out / "sensitivity.png",
                title=f"{cfg.name}: {e['name']}, sigma {e['sigma']:g} of range, {e['seeds']} seeds, "
                      f"{cfg.duration_s:g}-s horizon; dot: not different from 0 (t test, 95 %)",
                cpg_names=getattr(pb.ex.ctrl, "cpg_names", ()))


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
