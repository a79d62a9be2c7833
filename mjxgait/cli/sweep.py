"""``python -m mjxgait.sweep [CONFIG] [--set key=value ...] [--out DIR] [--resume DIR]``

Searches controller parameters with CMA-ES (evosax) on the batched MJX rollout, optionally
refines the best by gradient ascent (optax), and writes to its run folder: the resolved
``config.toml``, ``history.csv``, ``checkpoint.npz``, ``best_params.json``,
``summary.json`` (SPEC contract), ``score_history.png``, the best gait's ``best/`` folder
(summary, trajectory, figures, video) and ``population.npz``: the last evaluated
generation's candidates ``theta (pop, n_free)``, their search-time ``fitness (pop,)`` (NaN
where ``failed (pop,)``), every objective term ``term.<name> (pop,)``, ``names (n_free,)``
(free parameter names), ``generation`` and ``restart``. With no CONFIG it runs the embedded
default (a small sweep that finishes in minutes on a laptop CPU).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from mjxgait.cli.common import add_config_args, check_out_dir, list_or_require_config, load_params, run_main, setup_jax_env
from mjxgait.cli.console import make_parser


def _refine(cfg, ex, theta, quiet, rs=None):
    """Gradient refinement of ``theta`` on a shorter horizon (settings: ``rs``, default
    :func:`mjxgait.search.refine.refine_settings` of ``cfg``); kept only if the exact
    (full-duration) fitness improves. Next to its gain, the matched chance baseline: a random
    sign walk with Adam's step size scored at as many exact evaluations
    (:func:`mjxgait.search.refine.random_sign_baseline`). Returns (theta, info dict)."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from mjxgait.scenario.experiment import build_experiment
    from mjxgait.search.refine import random_sign_baseline, refine, refine_settings

    rs = refine_settings(cfg) if rs is None else rs
    short = cfg.with_(duration_s=rs["duration_s"])
    ex_s = build_experiment(short)
    ex_s = dataclasses.replace(ex_s, sim_cfg=dataclasses.replace(ex_s.sim_cfg, remat=True))

    def smooth(th):
        fit, _ = ex_s.score(ex_s.rollout(th[None]), smooth_temperature=0.02)
        return jnp.nan_to_num(fit[0], nan=-1e3)

    exact = jax.jit(ex.fitness)                     # one program for refine's and the baseline's batch
    t0 = time.perf_counter()
    rr = refine(smooth, theta, ex.spec, steps=rs["steps"], lr=rs["lr"], clip_norm=rs["clip"],
                n_perturb=rs["n_perturb"], perturb_scale=rs["perturb_scale"],
                key=jax.random.PRNGKey(cfg.seed), exact_fn=exact, progress=not quiet)
    wall = time.perf_counter() - t0
    n_eval = len(rr.eval_steps)
    t1 = time.perf_counter()
    base = random_sign_baseline(exact, theta, ex.spec, n_eval, rs["lr"], seed=cfg.seed)
    base["wall_s"] = time.perf_counter() - t1
    gain = float(rr.value - rr.value0) if np.isfinite(rr.value0) and np.isfinite(rr.value) else 0.0
    info = {"class": rs["class"], "steps": rs["steps"], "lr": rs["lr"], "horizon_s": rs["duration_s"],
            "n_perturb": rs["n_perturb"], "perturb_scale": rs["perturb_scale"],
            "improved": bool(rr.improved), "exact_before": float(rr.value0), "exact_after": float(rr.value),
            "gain": gain, "evaluations": n_eval,
            "gradient_rollouts": rs["steps"] * max(1, rs["n_perturb"]),
            "skipped_steps": int(np.sum(rr.skipped)),
            "grad_norm_median": float(np.nanmedian(rr.grad_norms)) if len(rr.grad_norms) else None,
            "wall_s": wall, "baseline": base,
            "beats_baseline": bool(gain > base["gain"])}
    return (np.asarray(rr.theta) if rr.improved else theta), info


def _parser():
    ap = make_parser("sweep", __doc__)
    add_config_args(ap, config_required=False)
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue a killed run from DIR/checkpoint.npz (uses DIR/config.toml)")
    ap.add_argument("--no-video", action="store_true", help="skip the best gait's video (slow on a CPU)")
    ap.add_argument("--force", action="store_true", help="start a new run in a non-empty --out folder "
                    "that holds no run (a folder with checkpoint.npz is never overwritten)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    ap.add_argument("--devices", type=int, default=None, metavar="N",
                    help="shard each generation's population over N local devices (0 = all; "
                         "overrides optimizer.devices; the population must be a multiple of N; "
                         "a resume may change it). On CPU, virtual devices need XLA_FLAGS="
                         "--xla_force_host_platform_device_count=N")
    return ap


def _main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if list_or_require_config(ap, args):
        return 0
    if args.devices is not None:
        args.overrides = list(args.overrides) + [f"optimizer.devices={args.devices}"]
    from mjxgait.scenario.config import ConfigError, load_config, to_toml

    # the command line's checks first, before jax is imported; the run folder is made only
    # once every check passed
    t0 = time.perf_counter()
    if args.resume is not None:
        out = args.resume
        if not (out / "config.toml").is_file() or not (out / "checkpoint.npz").is_file():
            raise ConfigError(f"--resume {out}: no config.toml/checkpoint.npz there")
        if args.config is not None:
            raise ConfigError("--resume takes its config from the run folder; drop CONFIG")
        cfg = load_config(out / "config.toml", args.overrides)
        check_out_dir(out, allow_nonempty=True)
    else:
        cfg = load_config(args.config, args.overrides)
        out = args.out or Path("runs") / f"{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        if (out / "checkpoint.npz").exists():
            raise ConfigError(f"{out} already holds a run; use --resume {out} or another --out")
        check_out_dir(out, allow_nonempty=args.force, hint="use --force to start a run there, or another --out",
                      create=False)
    setup_jax_env()
    from mjxgait.scenario.experiment import build_experiment
    from mjxgait.search.checkpoint import CheckpointError, read_checkpoint_meta
    from mjxgait.search.cmaes import CMAConfig
    from mjxgait.core.runinfo import Progress
    say = Progress(args.quiet)
    if args.resume is not None:
        try:
            saved = read_checkpoint_meta(out / "checkpoint.npz")
        except CheckpointError as e:
            raise ConfigError(str(e)) from None
    o = cfg.optimizer
    if o.devices < 0:
        raise ConfigError(f"optimizer.devices must be >= 0 (0 = all local devices), got {o.devices}")
    try:                              # devices is not in the resume fingerprint: may change
        cma = CMAConfig(population=o.population, generations=o.generations, sigma_init=o.sigma_init, bounds=o.bounds,
                        strategy=o.strategy, restarts=o.restarts, seed=cfg.seed,
                        chunk=cfg.sim.chunk or None, devices=o.devices,
                        max_wall_s=o.max_wall_s or None)
        n_dev = len(cma.resolve_devices())      # checks that the population splits over them
    except ValueError as e:
        raise ConfigError(f"optimizer.devices / optimizer.population: {e}") from None
    if args.resume is not None and saved.get("config") != cma.fingerprint():
        raise ConfigError(f"--resume {out}: the checkpoint was written with other optimizer settings "
                          f"({saved.get('config')}); only generations, target, chunk and devices may change")
    ex = build_experiment(cfg)
    theta0 = None
    if o.init == "shipped":
        if not ex.shipped_params_path().is_file():
            raise ConfigError(f"optimizer.init = 'shipped' but {ex.shipped_params_path()} does not exist")
        theta0 = load_params(ex.spec, ex.shipped_params_path())
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(to_toml(cfg))
    try:
        return _run(args, cfg, cma, n_dev, out, say, ex, theta0, t0)
    except KeyboardInterrupt as e:
        if (out / "checkpoint.npz").is_file():
            e.run_dir = out          # cli.run_main prints "continue with --resume <out>"
        else:
            say(f"interrupted before the first checkpoint: nothing to resume in {out}")
        raise


def _run(args, cfg, cma, n_dev, out, say, ex, theta0, t0) -> int:
    """Everything after the checks: search, refinement, the best gait's outputs."""
    from mjxgait.scenario.config import ConfigError
    from mjxgait.search.checkpoint import HISTORY_COLUMNS, CheckpointError
    from mjxgait.search.driver import run_cmaes
    from mjxgait.output.report import clean_json, evaluate_one, write_outputs
    from mjxgait.core.runinfo import SWEEP_UNITS, code_version, provenance, r4
    from mjxgait.output import plots

    o = cfg.optimizer
    if not args.quiet:
        print(f"[mjxgait] {cfg.name}: {cfg.controller.arch} controller, {ex.spec.n_free} free "
              f"parameters, population {cma.population} x {cma.generations} generations"
              f"{f' on {n_dev} devices' if n_dev > 1 else ''}, "
              f"{cfg.duration_s:g} s per rollout -> {out}", file=sys.stderr, flush=True)

    def fitness_terms(theta):       # + failed mask and per-candidate terms (population.npz)
        import jax.numpy as jnp
        fit, terms = ex.robust_score(theta)       # = score(rollout) unless objective.robust_starts > 1
        if "sim_s" not in terms:                  # simulated seconds per candidate (history.csv)
            terms["sim_s"] = jnp.full(fit.shape, cfg.duration_s * len(ex.start_offsets()), jnp.float32)
        return fit, terms.pop("failed") > 0, terms

    try:
        res = run_cmaes(fitness_terms, ex.spec, cma, out_dir=out, checkpoint_every=o.checkpoint_every,
                        resume=args.resume is not None, progress=not args.quiet, theta0=theta0)
    except CheckpointError as e:
        raise ConfigError(str(e)) from None
    theta = np.asarray(res.best_theta)
    from mjxgait.search.refine import refine_settings
    rs = refine_settings(cfg)
    refine_info = None
    if rs["steps"] > 0 and np.all(np.isfinite(theta)):
        say(f"gradient refinement of the best ({rs['steps']} steps, {rs['class']} defaults "
            f"where not set; then the matched random-sign baseline)")
        theta, refine_info = _refine(cfg, ex, theta, args.quiet, rs)
    elif o.refine_steps == -1:
        refine_info = {"class": rs["class"], "steps": 0,
                       "note": "off by default for this problem class (docs/gradients.md)"}
    say("evaluating the best parameters in full (-> best/)")
    ev = evaluate_one(ex, theta, say=say, cached=True)
    from mjxgait.core.versions import installed_versions
    best_params = ex.spec.save(out / "best_params.json", theta, fitness=ev["fitness"],
                               config=cfg.name, generations=res.generations,
                               versions=installed_versions())
    if cfg.output.figures and len(res.history):
        plots.score_history(res.history, list(HISTORY_COLUMNS), out / "score_history.png")
    best = write_outputs(ex, ev, out / "best", figures=cfg.output.figures,
                         video=cfg.output.video and not args.no_video, say=say,
                         extra=provenance(cfg.seed))
    sim_seconds = float(np.nansum(res.history[:, list(HISTORY_COLUMNS).index("sim_s")])) \
        if len(res.history) else 0.0
    summary = clean_json({
        "config": cfg.name, "best_score": ev["fitness"], "generations": res.generations,
        "population": res.population, "restarts": res.restarts, "evaluations": res.evaluations,
        "wall_s": time.perf_counter() - t0, "optimizer_wall_s": res.wall_s,
        "sim_seconds": sim_seconds, "best_params": str(best_params.resolve()),
        "n_free": ex.spec.n_free, "stop_reason": res.stop_reason, "refine": refine_info,
        "best_terms": ev["terms"], "best_gait": {k: best[k] for k in (
            "distance_m", "speed_m_s", "fell", "fall_time_s", "period_s", "xcorr", "xcorr_signals")},
        "history": "history.csv", "best_dir": "best",
        "seed": cfg.seed, "code_version": code_version(), "versions": installed_versions(),
        "units": SWEEP_UNITS,
        "search_best_score": res.best_fitness, "fitness_direction": "higher is better",
        "best_score_note": _rescored_note(cfg, res, refine_info, ev["fitness"]), "verdict": best["verdict"],
    })
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    if not args.quiet:
        g = summary["best_gait"]
        print(f"[mjxgait] best score {r4(summary['best_score'])} after {res.generations} generations "
              f"({summary['wall_s']:.0f} s): distance {r4(g['distance_m'])} m, fell={g['fell']}, "
              f"xcorr {r4(g['xcorr'])} -> {out / 'summary.json'}")
        print(f"[mjxgait] {summary['best_score_note']}")
        print(f"[mjxgait] verdict on the best: {best['verdict']}")
    return 0


def _rescored_note(cfg, res, refine_info, final: float) -> str:
    """Why the sweep's final best score differs from its progress bar's: what the final
    re-evaluation is, how the search had scored its best, and which way is better."""
    from mjxgait.core.runinfo import r4
    from mjxgait.search.fidelity import active_stages
    o, fid = cfg.objective, cfg.optimizer.fidelity
    how = [f"in a batch of {res.population} candidates, which need not round exactly as a lone rollout"]
    if o.robust_starts > 1:
        how.append(f"as the {o.robust_reduce} over {o.robust_starts} starts with forward speed offsets "
                   f"within +-{o.robust_speed:g} m/s")
    stages, _ = active_stages(fid.stages_s, fid.keep, cfg.duration_s)
    if stages:
        how.append(f"through the multi-fidelity stages ending at {', '.join(f'{t:g}' for t in stages)} s")
    refined = refine_info is not None and bool(refine_info.get("improved"))
    same = final is not None and r4(final) == r4(res.best_fitness)
    return (f"best score {r4(final)} = the best parameters{', after gradient refinement,' if refined else ''} "
            f"re-evaluated alone (one {cfg.duration_s:g}-s rollout from the nominal start); the progress "
            f"bar's {r4(res.best_fitness)}{' (the same)' if same else ''} is the search's score of its best"
            f"{' before refinement' if refined else ''} ({'; '.join(how)}). Fitness: higher is better")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
