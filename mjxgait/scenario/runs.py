"""The sweep's orchestration on one :class:`~mjxgait.scenario.experiment.Experiment`, without
files of its own: the optimiser settings of a config (:func:`cma_config`), the start point
(:func:`search_start`), the CMA-ES search (:func:`search`), and the gradient refinement of its
best (:func:`refine_settings`, :func:`refine_best`). The search layer gets plain callables
and settings from here; the Python API and the CLI shells (:mod:`mjxgait.cli.api.sweep`)
add the run folder's reports.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mjxgait.core.errors import ConfigError
from mjxgait.scenario.config import Config
from mjxgait.scenario.experiment import Experiment, build_experiment
from mjxgait.search.cmaes import CMAConfig
from mjxgait.search.refine import DEFAULT_PERTURB_SCALE, REFINE_DEFAULT, RefineSettings

#: Controller architectures that do not walk: the harness holds the body and one joint swings;
#: the limp feet at most brush the floor (docs/gallery.md, §5.1), the smoothest rollouts here.
HELD_ARCHS = ("single_joint",)
#: Config sentinels meaning "the default" (:data:`mjxgait.search.refine.REFINE_DEFAULT`):
#: optimizer.refine_steps / refine_perturb = -1, refine_lr / refine_duration_s /
#: refine_perturb_scale = 0.
AUTO = {"steps": -1, "lr": 0.0, "duration_s": 0.0, "n_perturb": -1, "perturb_scale": 0.0}
_KEYS = {"steps": "refine_steps", "lr": "refine_lr", "duration_s": "refine_duration_s",
         "n_perturb": "refine_perturb", "perturb_scale": "refine_perturb_scale"}


def cma_config(cfg: Config, **change) -> CMAConfig:
    """The optimiser settings of ``cfg`` (``optimizer.*``, ``seed``, ``sim.chunk``), with
    ``change`` (CMAConfig fields) applied; checks that the population splits over
    ``optimizer.devices``. Raises ConfigError."""
    o = cfg.optimizer
    if o.devices < 0:
        raise ConfigError(f"optimizer.devices must be >= 0 (0 = all local devices), got {o.devices}")
    try:                              # devices is not in the resume fingerprint: may change
        cma = CMAConfig.from_section(o, seed=cfg.seed, chunk=cfg.sim.chunk, **change)
        cma.resolve_devices()         # checks that the population splits over them
    except ValueError as e:
        raise ConfigError(f"optimizer.devices / optimizer.population: {e}") from None
    return cma


def search_start(ex: Experiment, load=None) -> np.ndarray | None:
    """The search's initial mean by ``optimizer.init``: the shipped parameters
    (:meth:`Experiment.shipped_params_path`, read by ``load(spec, path)``, default
    :meth:`ParamSpec.load`) for ``"shipped"``, None (the controller defaults) otherwise."""
    if ex.cfg.optimizer.init != "shipped":
        return None
    p = ex.shipped_params_path()
    if not p.is_file():
        raise ConfigError(f"optimizer.init = 'shipped' but {p} does not exist")
    return (load or (lambda spec, path: spec.load(path)))(ex.spec, p)


def search(ex: Experiment, cma: CMAConfig, *, out_dir: Path | None = None, resume: bool = False,
           progress=True, theta0=None, callbacks=()):
    """CMA-ES on :meth:`Experiment.search_fitness` (:func:`mjxgait.search.driver.run_cmaes`):
    with ``out_dir`` the run folder's history.csv, checkpoint.npz and population.npz (not
    best_params.json: the sweep writes its final choice once, after refinement); ``progress``:
    a bool or the progress callback (the shells' bar with compile lines). Returns the
    :class:`~mjxgait.search.driver.CMAResult`."""
    from mjxgait.search.driver import run_cmaes
    return run_cmaes(ex.search_fitness, ex.spec, cma, out_dir=out_dir,
                     checkpoint_every=ex.cfg.optimizer.checkpoint_every, resume=resume,
                     progress=progress, theta0=theta0, callbacks=callbacks, best_params=False)


# -- gradient refinement of the best ------------------------------------------------------------
def problem_class(cfg: Config) -> str:
    """The refinement class of a resolved config, recorded with the refinement: ``"held"`` (a
    controller that does not walk, in the harness: :data:`HELD_ARCHS`), ``"harness"`` (walking
    in the harness: foot contacts, part of the weight on the harness) or ``"contact"``
    (harness-free: the feet carry the body through every contact). Every class has the same
    default today (:data:`mjxgait.search.refine.REFINE_DEFAULT`)."""
    if not cfg.harness.enabled:
        return "contact"
    return "held" if cfg.controller.arch in HELD_ARCHS else "harness"


def refine_settings(cfg: Config) -> RefineSettings:
    """Effective refinement settings of a config: each ``optimizer.refine_*`` key, or
    :data:`~mjxgait.search.refine.REFINE_DEFAULT`'s value where the key holds its :data:`AUTO`
    sentinel; ``duration_s`` capped at the config's, ``perturb_scale`` 0 with ``n_perturb`` > 0
    -> :data:`~mjxgait.search.refine.DEFAULT_PERTURB_SCALE`, ``clip`` = ``optimizer.refine_clip``."""
    o = cfg.optimizer
    out = {}
    for k, key in _KEYS.items():
        v = getattr(o, key)
        out[k] = getattr(REFINE_DEFAULT, k) if v == AUTO[k] else v
    out["duration_s"] = min(float(out["duration_s"]), float(cfg.duration_s))
    if out["n_perturb"] > 0 and out["perturb_scale"] <= 0:
        out["perturb_scale"] = DEFAULT_PERTURB_SCALE
    return RefineSettings(**out, clip=o.refine_clip)


def refine_best(ex: Experiment, theta, rs: RefineSettings | None = None, *, progress: bool = False):
    """Gradient refinement of ``theta`` on a shorter horizon (settings ``rs``, default
    :func:`refine_settings` of ``ex.cfg``); kept only if the exact (full-duration) fitness
    improves. Next to its gain, the matched chance baseline: a random sign walk with Adam's
    step size scored at as many exact evaluations
    (:func:`mjxgait.search.refine.random_sign_baseline`). Returns (theta, info dict of
    summary.json's ``refine``)."""
    import jax
    import jax.numpy as jnp

    from mjxgait.search.refine import random_sign_baseline, refine

    cfg = ex.cfg
    rs = refine_settings(cfg) if rs is None else rs
    ex_s = build_experiment(cfg.with_({"duration_s": rs.duration_s, "sim.remat": cfg.optimizer.refine_remat}))

    def smooth(th):
        fit, _ = ex_s.score(ex_s.rollout(th[None]), smooth_temperature=0.02)
        return jnp.nan_to_num(fit[0], nan=-1e3)

    exact = jax.jit(ex.fitness)                     # one program for refine's and the baseline's batch
    t0 = time.perf_counter()
    rr = refine(smooth, theta, ex.spec, steps=rs.steps, lr=rs.lr, clip_norm=rs.clip,
                n_perturb=rs.n_perturb, perturb_scale=rs.perturb_scale,
                key=jax.random.PRNGKey(cfg.seed), exact_fn=exact, progress=progress)
    wall = time.perf_counter() - t0
    n_eval = len(rr.eval_steps)
    t1 = time.perf_counter()
    base = random_sign_baseline(exact, theta, ex.spec, n_eval, rs.lr, seed=cfg.seed)
    base["wall_s"] = time.perf_counter() - t1
    gain = float(rr.value - rr.value0) if np.isfinite(rr.value0) and np.isfinite(rr.value) else 0.0
    info = {"class": problem_class(cfg), "steps": rs.steps, "lr": rs.lr, "horizon_s": rs.duration_s,
            "n_perturb": rs.n_perturb, "perturb_scale": rs.perturb_scale,
            "improved": bool(rr.improved), "exact_before": float(rr.value0), "exact_after": float(rr.value),
            "gain": gain, "evaluations": n_eval,
            "gradient_rollouts": rs.steps * max(1, rs.n_perturb),
            "skipped_steps": int(np.sum(rr.skipped)),
            "grad_norm_median": float(np.nanmedian(rr.grad_norms)) if len(rr.grad_norms) else None,
            "wall_s": wall, "baseline": base,
            "beats_baseline": bool(gain > base["gain"])}
    return (np.asarray(rr.theta) if rr.improved else theta), info


def maybe_refine(ex: Experiment, theta, *, progress: bool = False, say=None):
    """:func:`refine_best` when refinement is on (``steps`` > 0) and ``theta`` is finite;
    returns (theta, info): info None when off by the config, a note when off by default."""
    rs = refine_settings(ex.cfg)
    if rs.steps > 0 and np.all(np.isfinite(theta)):
        if say is not None:
            say(f"gradient refinement of the best ({rs.steps} steps, {problem_class(ex.cfg)} defaults "
                f"where not set; then the matched random-sign baseline)")
        return refine_best(ex, theta, rs, progress=progress)
    if ex.cfg.optimizer.refine_steps == AUTO["steps"]:
        return theta, {"class": problem_class(ex.cfg), "steps": 0,
                       "note": "off by default for this problem class (docs/gradients.md)"}
    return theta, None
