"""A sensitivity problem from a config: the batched measure function of
:mod:`mjxgait.analysis.smooth_measures` on an :class:`~mjxgait.scenario.experiment.Experiment`,
the parameters it is differentiated by, and how config scalars become parameters.

sigma_s as a parameter. Every spinal network reads its frequency gain from the parameter
``rg.sigma_s`` unless the MLR supplies sigma_s (:mod:`mjxgait.spinal.network`,
``SpinalController.step``): the config key ``mlr.sigma_s`` > 0 (a constant, as in
``single_joint``: 75) or a schedule ``mlr.schedules.sigma_s``. With the constant, the
parameter is ignored and its derivative is 0 by construction, which is not what a
researcher asking for d/d sigma_s means. :func:`lift_config` therefore *lifts* the
constant into the parameter: the config is rebuilt with ``mlr.sigma_s = 0`` and the point
gets ``rg.sigma_s`` = the config's value (the same controller: the step uses the
parameter exactly where it used the MLR value), and ``rg.sigma_s`` is freed if the config
fixed it (``controller.fixed``). A sigma_s *schedule* cannot be lifted (it is a function of time); then
``rg.sigma_s`` is reported in :attr:`Problem.inert`.
"""
from __future__ import annotations

import contextlib
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from mjxgait.analysis.smooth_measures import available_measures, smooth_measures, window_start
from mjxgait.core.errors import ConfigError
from mjxgait.scenario.config import Config
from mjxgait.scenario.experiment import Experiment, build_experiment

SIGMA_PARAM = "rg.sigma_s"
#: diagnostic columns appended to every measure vector (not differentiated in reports)
DIAGNOSTICS = ("peak_foot_load_bw", "limit_fraction", "failed")
LIMIT_MARGIN_RAD = float(np.deg2rad(1.0))   # a joint this close to its range is on its limit
RG_ARCHS = ("single_joint", "joint6", "muscle8", "phase4", "muscle8_reflex")


def lift_config(cfg: Config) -> tuple[Config, dict]:
    """(config to build, lifted) where lifted = {"mlr.sigma_s": {"param": "rg.sigma_s",
    "value": v}} when a constant ``mlr.sigma_s`` = v > 0 of a spinal network was turned
    into the parameter (module doc), else {}. ``cfg`` itself is immutable."""
    if cfg.controller.arch not in RG_ARCHS or not cfg.mlr.sigma_s > 0:
        return cfg, {}
    v = float(cfg.mlr.sigma_s)
    fixed = [n for n in cfg.controller.fixed if n != SIGMA_PARAM]
    out = cfg.with_({"mlr.sigma_s": 0.0, "controller.fixed": fixed})
    return out, {"mlr.sigma_s": {"param": SIGMA_PARAM, "value": v}}


@dataclass(frozen=True, eq=False)
class Problem:
    """ex: the experiment (lifted config); lifted: see :func:`lift_config`; measures: the
    measure names (columns 0..M-1 of :meth:`evaluate`, then :data:`DIAGNOSTICS`);
    inert: free parameters the controller ignores (derivative 0 by construction)."""

    ex: Experiment
    lifted: dict
    measures: tuple[str, ...]
    inert: tuple[str, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return self.ex.spec.free_names

    @property
    def ranges(self) -> np.ndarray:
        """(n_free,) upper - lower bound of each free parameter [parameter units]."""
        return (self.ex.spec.upper() - self.ex.spec.lower()).astype(np.float32)

    def point(self, theta) -> np.ndarray:
        """A free vector with the lifted config values put in (e.g. rg.sigma_s = 75)."""
        theta = np.array(theta, np.float32)
        for d in self.lifted.values():
            theta[self.names.index(d["param"])] = d["value"]
        return theta

    def evaluate(self, theta):
        """theta (B, n_free) -> (B, M + 3): the smooth measures, then (:data:`DIAGNOSTICS`)
        the peak per-foot vGRF [BW] and the fraction of samples with a joint within 1 deg
        of its range (MJX's joint-limit constraint), both over the alive samples after
        skip_s, and 1.0 for a failed (non-finite) rollout. Measures of a failed rollout are
        NaN. Pure, traceable (jvp, vmap)."""
        ex, o = self.ex, self.ex.cfg.objective
        dt = ex.sim_cfg.record_dt
        res = ex.rollout(theta)
        m = smooth_measures(res.traj, res.aux, ex.reference, dt=dt, skip_s=o.skip_s,
                            signals=ex.signals, periods=ex.periods, n_shifts=o.n_shifts,
                            names=self.measures)
        failed = res.metrics.failed
        m = jnp.where(failed[:, None], jnp.nan, m)
        k0 = window_start(o.skip_s, dt)
        F = (res.traj.grf_heel + res.traj.grf_toe)[:, k0:]             # (B, W, 2)
        alive = res.traj.alive[:, k0:, None]
        peak = jnp.max(jnp.where(alive, F, 0.0), axis=(1, 2))
        q = res.traj.joint_angle[:, k0:]                                 # (B, W, 6)
        lo, hi = (jnp.asarray(ex.gm.joint_range[:, c], jnp.float32) for c in (0, 1))
        on = jnp.any((q <= lo + LIMIT_MARGIN_RAD) | (q >= hi - LIMIT_MARGIN_RAD), -1)
        lim = jnp.sum(on & alive[..., 0], -1) / jnp.maximum(jnp.sum(alive[..., 0], -1), 1)
        return jnp.concatenate([m, peak[:, None], lim[:, None].astype(m.dtype),
                                failed[:, None].astype(m.dtype)], -1)

    @functools.cached_property
    def evaluate_jit(self):
        import jax
        return jax.jit(self.evaluate)

    def diagnostics(self, value) -> dict[str, float]:
        """The :data:`DIAGNOSTICS` columns of one :meth:`evaluate` row ``value (M + 3,)`` by
        name: ``peak_foot_load_bw`` [BW], ``limit_fraction`` [1], ``failed`` (1.0 or 0.0)."""
        M = len(self.measures)
        return {n: float(value[M + k]) for k, n in enumerate(DIAGNOSTICS)}

    def check_point(self, value) -> None:
        """ConfigError if the rollout of the row ``value`` failed (non-finite state)."""
        if self.diagnostics(value)["failed"] > 0:
            raise ConfigError("the rollout at this parameter set fails (non-finite state): no sensitivity there")


class SensitivitySettings(NamedTuple):
    """How :func:`estimate` differentiates: ``estimator`` "auto" | "fwd" | "es"; ``seeds``
    independent estimates per derivative (>= 2); ``pairs`` antithetic pairs per seed (es);
    ``batch`` rollouts (es) or jvps (fwd) per compiled call; ``sigma`` smoothing width as a
    fraction of each parameter's range (None: the estimator's default); ``fd_step`` central
    finite-difference step, fraction of the range."""

    estimator: str = "auto"
    seeds: int = 4
    pairs: int = 16
    batch: int = 32
    sigma: float | None = None
    fd_step: float = 0.004


class _Quiet:
    def __call__(self, msg: str) -> None:
        pass

    def step(self, msg: str):
        return contextlib.nullcontext()


def estimate(pb: Problem, theta, wrt, fd_idx, st: SensitivitySettings, say=None):
    """Run the chosen estimator at the point ``theta (n_free,)`` w.r.t. the free parameters
    ``wrt`` (indices), with finite differences for ``fd_idx``: (Sensitivity, estimator,
    reason). ``auto`` first rolls out the point (in the ES program's batch shape, so ES reuses
    that compile) and applies :func:`mjxgait.analysis.sensitivity.choose_estimator` to its
    named :meth:`Problem.diagnostics`. ``say``: a progress reporter (call and ``step``)."""
    import jax
    from mjxgait.analysis import sensitivity as sens
    say = say or _Quiet()
    cfg, M, S, N = pb.ex.cfg, len(pb.measures), st.seeds, st.pairs
    fd_pts = sens.fd_points(theta, pb.ranges, fd_idx, st.fd_step) if fd_idx else None
    n_extra = 0 if fd_pts is None else len(fd_pts)
    key = jax.random.PRNGKey(cfg.seed)
    est, reason, value = st.estimator, "requested", None
    es_batch = min(st.batch, 2 * S * N + n_extra)
    if est == "auto" and "rhythm_hz" in pb.measures and M == 1:
        est, reason = sens.choose_estimator(body_measures=False, ground_contact=False)
        say(f"auto -> {est}: {reason}")
    elif est == "auto":
        with say.step("nominal rollout (contacts decide the estimator; compiling first)"):
            value = sens.map_batched(pb.evaluate_jit, theta[None], es_batch)[0]
        pb.check_point(value)
        d = pb.diagnostics(value)
        est, reason = sens.choose_estimator(
            ground_contact=bool(d["peak_foot_load_bw"] > sens.CONTACT_THRESHOLD_BW),
            peak_load_bw=d["peak_foot_load_bw"],
            limit_contact=bool(d["limit_fraction"] > 0), limit_fraction=d["limit_fraction"])
        say(f"auto -> {est}: {reason}")
    sigma = sens.DEFAULT_SIGMA[est] if st.sigma is None else st.sigma
    if est == "es" and not sigma > 0:
        raise ConfigError("--sigma 0 is not possible with the es estimator")
    if est == "fwd":
        n_jvp = len(wrt) * (2 * S + 1 if sigma > 0 else 1) + n_extra
        with say.step(f"forward mode: {n_jvp} jvps of the {cfg.duration_s:g}-s rollout (compiling first)"):
            res = sens.fwd_sensitivity(pb.evaluate, theta, pb.ranges, wrt, sigma=sigma, seeds=S, key=key,
                                       batch=st.batch, extra_points=fd_pts)
    else:
        with say.step(f"ES: {2 * S * N + n_extra + (value is None)} rollouts of {cfg.duration_s:g} s"):
            res = sens.es_sensitivity(pb.evaluate_jit, theta, pb.ranges, wrt, sigma=sigma, pairs=N, seeds=S,
                                      key=key, batch=es_batch, extra_points=fd_pts, value=value)
    pb.check_point(res.value)
    return res, est, reason


def build_problem(cfg: Config, measures: Sequence[str] | None = None) -> Problem:
    """Problem of a validated config (:func:`mjxgait.scenario.config.load_config`);
    ``measures``: names (default every measure the controller has). Raises ConfigError
    for unknown measure names."""
    built, lifted = lift_config(cfg)
    ex = build_experiment(built)
    has_rg = getattr(ex.ctrl, "rg_model", None) is not None
    avail = available_measures(has_rg)
    if measures is None:
        measures = avail
    else:
        measures = tuple(measures)
        bad = [m for m in measures if m not in avail]
        if bad:
            raise ConfigError(f"unknown measure(s) {bad} for {cfg.name}; known: {', '.join(avail)}")
        if not measures:
            raise ConfigError("no measures selected")
    sched = cfg.mlr.schedules.get("sigma_s")
    inert = (SIGMA_PARAM,) if (has_rg and sched is not None and not lifted
                               and SIGMA_PARAM in ex.spec.free_names) else ()
    return Problem(ex, lifted, tuple(measures), inert)
