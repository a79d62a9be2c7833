"""One resolved config -> model, controller, rollout and scoring, wired once.

:class:`Experiment` is the thin shell shared by ``sweep``, ``simulate``, ``bench`` and the
notebooks. Its :meth:`fitness` is a pure function of a batch of free parameter vectors
``theta (B, n_free)`` (jit-traceable, so the optimiser can jit ask -> rollout -> score ->
tell as one generation).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.body import model as mdl
from mjxgait.analysis import objectives
from mjxgait.body import sim
from mjxgait.body.init_state import InitState
from mjxgait.scenario.config import SWEEPS_DIR, Config, ConfigError
from mjxgait.core.controller import Controller
from mjxgait.core.params import ParamSpec
from mjxgait.spinal import registry
from mjxgait.analysis.reference import Reference, load_default_reference
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES
from mjxgait.core.batching import map_chunked


def make_controller_from_config(cfg: Config, body: "mdl.BodyFacts | None" = None) -> Controller:
    """Controller named by ``controller.arch``, built by :func:`mjxgait.spinal.registry.make`
    from ``controller.options``, the control tick, the MLR table and ``body`` (the loaded
    model's :class:`~mjxgait.body.model.BodyFacts`, for controllers that need its body weight
    or geometry)."""
    sigma = cfg.mlr.sigma_s
    return registry.make(cfg.controller.arch, cfg.controller.options, dt=cfg.sim.control_dt,
                         mlr=cfg.mlr.schedules, sigma_s=sigma if sigma > 0 else None, body=body)


def xcorr_signal_names(cfg: Config, reference: Reference) -> tuple[str, ...]:
    names = list(JOINT_NAMES)
    parts = cfg.objective.signals.split("+")
    if "emg" in parts:
        names += [f"emg.{m}" for m in MUSCLE_NAMES if f"emg.{m}" in reference.signal_names]
    if "grf" in parts:
        names += ["grf.vertical_r", "grf.vertical_l"]
    return tuple(names)


@dataclass(frozen=True, eq=False)
class Experiment:
    cfg: Config
    gm: mdl.GaitModel
    ctrl: Controller
    spec: ParamSpec            # controller spec with the config's free/fixed choice
    sim_cfg: sim.SimConfig
    reference: Reference       # the human reference, every signal (the xcorr selects ``signals``)
    signals: tuple[str, ...]
    periods: np.ndarray

    # -- parameters -----------------------------------------------------------------------
    def expand(self, theta):
        """Free vectors (..., n_free) -> full controller vectors (..., n_all)."""
        return self.spec.expand(theta)

    def shipped_params_path(self) -> Path:
        """``sweeps/params/<name>.json``; a config without its own file that ``extends`` one
        with a file (an experiment over a gait: ``human_fog`` over ``human_walk_cpg``) uses
        its nearest ancestor's. The path of the config's own (absent) file otherwise."""
        own = SWEEPS_DIR / "params" / f"{self.cfg.name}.json"
        if own.is_file():
            return own
        try:
            from mjxgait.scenario.config import config_lineage
            names = config_lineage(self.cfg.name)[1:]
        except ConfigError:          # a config built in code, not from a file
            names = []
        return next((p for p in (SWEEPS_DIR / "params" / f"{n}.json" for n in names) if p.is_file()), own)

    def initial_theta(self) -> np.ndarray:
        """Shipped best-known parameters for this config if present, else the defaults."""
        p = self.shipped_params_path()
        return self.spec.load(p) if p.is_file() else self.spec.defaults(free_only=True)

    # -- rollout and scoring ----------------------------------------------------------------
    def rollout(self, theta, data0=None, scen=None):
        """Batched rollout (vmap; pure; jit it). theta: (B, n_free); ``data0``: one start
        state for every candidate (default the config's standing start); ``scen``: one
        scenario row for every candidate (:data:`mjxgait.body.sim.SCENARIO_FIELDS`, see
        :mod:`mjxgait.scenario.scenarios`; None = the config's own). With ``sim.chunk`` > 0 a
        larger batch runs ``chunk`` candidates at a time (``lax.map``), bounding memory."""
        P = self.expand(jnp.asarray(theta, jnp.float32))
        one = functools.partial(sim.rollout, self.gm, self.ctrl, self.sim_cfg, data0=data0, scen=scen)
        c = int(self.cfg.sim.chunk)
        return map_chunked(one, P, c)

    def score(self, res: sim.RolloutResult, smooth_temperature: float | None = None,
              skip_s: float | None = None, obj: "objectives.ObjectiveRows | None" = None):
        """(fitness (B,), terms dict of (B,)). Failed candidates get NaN fitness (the
        optimiser gives them its worst value). ``skip_s``: override of objective.skip_s
        (partial trajectories of :mod:`mjxgait.search.fidelity`); ``obj``: per-candidate
        weights and targets (a portfolio's islands: :mod:`mjxgait.scenario.portfolio_problem`)."""
        fit, terms = objectives.evaluate(
            res.traj, self.cfg.objective, dt=self.sim_cfg.record_dt, reference=self.reference,
            signals=self.signals, periods=self.periods, skip_s=skip_s,
            smooth_temperature=smooth_temperature, fail_fitness=jnp.nan, rows=obj, **self.cost_kw)
        failed = res.metrics.failed
        terms = dict(terms, failed=failed.astype(jnp.float32))
        return jnp.where(failed, jnp.nan, fit), terms

    @functools.cached_property
    def cost_kw(self) -> dict:
        """The model's facts that the objective terms need (:func:`mjxgait.analysis.objectives.
        evaluate`): joint range (6, 2) [rad] and body mass [kg]."""
        return dict(joint_range=self.gm.joint_range, body_mass=self.gm.body_weight / 9.81)

    def start_offsets(self) -> np.ndarray:
        """(S,) initial forward-speed offsets [m/s] of the robust starts (``objective.
        robust_starts`` evenly over ±``robust_speed``; ``[0]`` when S = 1). Deterministic,
        so a resumed sweep scores exactly as an uninterrupted one."""
        o = self.cfg.objective
        n = int(o.robust_starts)
        return np.zeros(1) if n == 1 else np.linspace(-o.robust_speed, o.robust_speed, n)

    def start_scores(self, theta):
        """Fitness (S, B) and terms {k: (S, B)} of each candidate from each perturbed start:
        the nominal scenario row (:func:`mjxgait.scenario.scenarios.nominal_row`) with its
        start speed offset by :meth:`start_offsets`; ``lax.map`` over the starts of a vmap
        over the candidates (one compiled rollout)."""
        from mjxgait.body.sim import SCENARIO_FIELDS
        from mjxgait.scenario.scenarios import nominal_row
        row = nominal_row(self.cfg, np.asarray(self.gm.mj_model.opt.gravity))
        row0 = jnp.asarray([row[f] for f in SCENARIO_FIELDS], jnp.float32)

        def one_start(dv):
            return self.score(self.rollout(theta, scen=row0.at[0].set(dv)))

        return jax.lax.map(one_start, jnp.asarray(self.start_offsets(), jnp.float32))

    def robust_score(self, theta):
        """Fitness (B,) and terms over the perturbed starts (``objective.robust_starts`` > 1):
        the ``objective.robust_reduce`` (min or mean) of :meth:`start_scores`, NaN if any
        start failed; terms are means over the starts (``failed``: any). With one start this
        is :meth:`score` of :meth:`rollout`. This is what the sweep optimises; reports
        (``simulate``, ``best/``) show the nominal start."""
        fid = self.cfg.optimizer.fidelity
        from mjxgait.search.fidelity import active_stages
        stages, keep = active_stages(fid.stages_s, fid.keep, self.cfg.duration_s)
        if stages:
            return self.staged_score(theta, stages, keep)
        if len(self.start_offsets()) == 1:
            return self.score(self.rollout(theta))
        fits, terms = self.start_scores(theta)
        return reduce_starts(fits, terms, self.cfg.objective.robust_reduce)

    def staged_score(self, theta, stages_s, keep):
        """Fitness (B,) and terms {name: (B,)} of ``theta (B, n_free)`` under multi-fidelity
        evaluation (:mod:`mjxgait.search.fidelity`): the search gets this experiment's rollout
        as plain ``start`` / ``advance`` / ``score`` / ``alive`` callables. Extra terms ``sim_s``
        (simulated seconds of each candidate) and ``stage`` (stages it was simulated in); a
        partial trajectory is scored with ``skip_s`` at most a quarter of its length.
        jit-traceable."""
        from mjxgait.search.fidelity import stage_bounds, stage_sizes, staged
        P = self.expand(jnp.asarray(theta, jnp.float32))
        gm, ctrl, cfg = self.gm, self.ctrl, self.sim_cfg
        rdt = cfg.record_dt
        skip0 = float(self.cfg.objective.skip_s)

        def advance(p, c, n):
            c, (tr, _, _) = sim.rollout_advance(gm, ctrl, cfg, p, c, n)
            return c, tr

        def score(carry, traj, n, last, p=None):
            metrics = jax.vmap(lambda c: sim.rollout_metrics(gm, cfg, c))(carry)
            res = sim.RolloutResult(traj, {}, metrics, None)
            return self.score(res, skip_s=None if last else min(skip0, 0.25 * n * rdt))

        return staged(P, start=lambda p: sim.rollout_start(gm, ctrl, cfg, p), advance=advance,
                      score=score, alive=lambda c: c.alive,
                      bounds=stage_bounds(stages_s, cfg.duration_s, rdt),
                      sizes=stage_sizes(P.shape[0], keep), record_dt=rdt)

    def search_fitness(self, theta):
        """What the sweep's CMA-ES optimises (:func:`mjxgait.search.cmaes.make_generation`'s
        ``fitness_fn``): theta (B, n_free) -> (fitness (B,), failed (B,) bool, terms
        {name: (B,)}), :meth:`robust_score` with the term ``sim_s`` (simulated seconds per
        candidate: the full duration per start unless the multi-fidelity stages report it)."""
        fit, terms = self.robust_score(theta)
        if "sim_s" not in terms:
            terms["sim_s"] = jnp.full(fit.shape, self.cfg.duration_s * len(self.start_offsets()), jnp.float32)
        return fit, terms.pop("failed") > 0, terms

    def fitness(self, theta):
        """theta (B, n_free) -> fitness (B,), higher is better, NaN = failed."""
        return self.score(self.rollout(theta))[0]

    @functools.cached_property
    def evaluate_jit(self):
        """Jitted theta (B, n_free) -> (RolloutResult, fitness, terms)."""
        def f(theta):
            res = self.rollout(theta)
            fit, terms = self.score(res)
            return res, fit, terms
        return jax.jit(f)


def reduce_starts(fits, terms, how: str = "min"):
    """(S, B) fitness and {k: (S, B)} terms -> (B,) fitness (min or mean over the starts,
    NaN where any start failed or is not finite: :func:`mjxgait.scenario.scenarios.reduce_scores`)
    and {k: (B,)} (means; ``failed``: any)."""
    from mjxgait.scenario.scenarios import reduce_scores
    fit, failed = reduce_scores(fits, terms["failed"] > 0, how)
    out = {k: jnp.mean(v, axis=0) for k, v in terms.items()}
    out["failed"] = failed.astype(jnp.float32)
    return fit, out


def init_state_path(name: str) -> Path:
    """``sim.init_state``: a JSON path as given, else ``sweeps/init_states/<name>.json``."""
    for c in (Path(name), SWEEPS_DIR / "init_states" / name, SWEEPS_DIR / "init_states" / f"{name}.json"):
        if c.is_file():
            return c
    raise ConfigError(f"sim.init_state: {name!r} is neither a file nor a name in {SWEEPS_DIR / 'init_states'}")


def load_init_state(name: str) -> "InitState | None":
    """The :class:`~mjxgait.body.init_state.InitState` of ``sim.init_state`` ("" = None)."""
    if not name:
        return None
    try:
        return InitState.load(init_state_path(name))
    except (ValueError, OSError) as e:
        raise ConfigError(f"sim.init_state: {e}") from None


def build_experiment(cfg: Config) -> Experiment:
    """Resolve every part of a validated config (see :mod:`mjxgait.scenario.config`)."""
    s = cfg.sim
    try:
        mu = cfg.muscle
        gm = mdl.load_model(cfg.model, timestep=s.timestep or None,
                            iterations=s.iterations or None, ls_iterations=s.ls_iterations or None,
                            muscle_model=mu.model, compliant=tuple(mu.muscles), slope_deg=s.slope_deg,
                            tendon_strain=mu.tendon_strain, fiber_damping=mu.fiber_damping)
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None
    except ValueError as e:
        raise ConfigError(f"muscle.muscles: {e}") from None
    try:
        sim_cfg = sim.SimConfig.from_sections(cfg.duration_s, s, cfg.harness, load_init_state(s.init_state))
        sim_cfg.counts(gm.timestep)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    ctrl = make_controller_from_config(cfg, gm.facts)
    spec = ctrl.spec
    try:
        if cfg.controller.fixed:
            spec = spec.with_fixed(cfg.controller.fixed)
        if cfg.controller.free:
            spec = spec.with_fixed(cfg.controller.free, fixed=False)
    except ValueError as e:
        raise ConfigError(f"controller.fixed/free: {e}") from None
    if spec.n_free == 0:
        raise ConfigError("no free parameters left to optimise")
    o = cfg.objective
    fid = cfg.optimizer.fidelity
    try:
        from mjxgait.search.fidelity import active_stages, check_fidelity
        check_fidelity(fid.stages_s, fid.keep, cfg.duration_s, s.record_dt)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if active_stages(fid.stages_s, fid.keep, cfg.duration_s)[0] \
            and o.robust_starts > 1:
        raise ConfigError("optimizer.fidelity and objective.robust_starts > 1 cannot be combined yet")
    sb = o.speed_band
    if len(sb) != 2 or not all(isinstance(x, (int, float)) for x in sb) or not sb[0] <= sb[1]:
        raise ConfigError(f"objective.speed_band must be [lo, hi] with lo <= hi, got {list(sb)!r}")
    if not o.period_min < o.period_max:
        raise ConfigError("objective.period_min must be < objective.period_max")
    unknown = set(o.weights) - set(objectives.TERMS)
    if unknown:
        raise ConfigError(f"objective.weights: unknown terms {sorted(unknown)}; known: {list(objectives.TERMS)}")
    reference = load_default_reference()
    signals = xcorr_signal_names(cfg, reference)
    periods = np.linspace(o.period_min, o.period_max, o.n_periods).astype(np.float32)
    return Experiment(cfg, gm, ctrl, spec, sim_cfg, reference, signals, periods)
