"""Upper controller (MLR, thesis Fig. 2.5, §5.1–§5.4): time schedules of the descending
signals, evaluated inside jit as functions of the time t.

Signals (:class:`MLRSignals`):
  i_inj      amplitude of the injected sine current of every RG (§5.1: "sinusoidal i_inj");
             the current of CPG c is ``i_inj(t) * sin(2 pi f_inj t + P_c)``, P_c its phase
             (Table B.1 ``i_inj P``), + pi on the left leg. Default 0 (no injection).
  sigma_s    RG frequency gain (Eq. 2.7/2.8); None = each architecture's parameter
             ``rg.sigma_s`` (tunable), a schedule = MLR drives it (it replaces the parameter).
  alpha_mlr  PF slope gain (Eq. 2.10), default 1.
  theta_mlr  PF threshold shift (Eq. 2.10), default 0; 5 clamps the CPG output (§5.3.3).
  sens_sens  reflex gain in u = max(u_CPG, sens_sens * u_reflex) (§5.4, §5.5), default 1.

A :class:`Schedule` is built from a config value: a number (constant), a list of
``[t, v]`` pairs (piecewise constant: v_i holds from t_i until t_{i+1}; before t_0 the first
value), or ``{"points": [[t, v], ...], "mode": "step" | "linear"}`` (linear: ``jnp.interp``,
constant outside). Everything is hashable (frozen dataclasses of tuples), so a controller
closing over an :class:`MLRConfig` can be jitted.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping, NamedTuple

import jax.numpy as jnp

_MODES = ("step", "linear")


@dataclass(frozen=True)
class Schedule:
    """Piecewise constant ("step") or piecewise linear ("linear") function of time."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    mode: str = "step"

    def __post_init__(self):
        if len(self.times) != len(self.values) or not self.times:
            raise ValueError("schedule needs equally many (>= 1) times and values")
        if any(b < a for a, b in zip(self.times, self.times[1:])):
            raise ValueError(f"schedule times must be non-decreasing: {self.times}")
        if self.mode not in _MODES:
            raise ValueError(f"schedule mode {self.mode!r} not in {_MODES}")

    @classmethod
    def constant(cls, v: float) -> "Schedule":
        return cls((0.0,), (float(v),))

    @classmethod
    def from_config(cls, cfg: Any, mode: str = "step") -> "Schedule":
        """Number, ``[[t0, v0], [t1, v1], ...]`` or ``{"points": [...], "mode": ...}``."""
        if isinstance(cfg, Schedule):
            return cfg
        if isinstance(cfg, (int, float)):
            return cls.constant(cfg)
        if isinstance(cfg, Mapping):
            unknown = set(cfg) - {"points", "mode"}
            if unknown:
                raise ValueError(f"unknown schedule keys {sorted(unknown)}")
            return cls.from_config(cfg["points"], cfg.get("mode", mode))
        try:
            pts = [(float(t), float(v)) for t, v in cfg]
        except (TypeError, ValueError):
            raise ValueError(f"schedule must be a number or a list of [t, v] pairs, got {cfg!r}") from None
        return cls(tuple(t for t, _ in pts), tuple(v for _, v in pts), mode)

    def __call__(self, t):
        """Value at time t (scalar or array) [same units as values]."""
        t = jnp.asarray(t, jnp.float32)
        ts = jnp.asarray(self.times, jnp.float32)
        vs = jnp.asarray(self.values, jnp.float32)
        if self.mode == "linear":
            return jnp.interp(t, ts, vs)
        k = jnp.clip(jnp.searchsorted(ts, t, side="right") - 1, 0, len(self.times) - 1)
        return vs[k]


class MLRSignals(NamedTuple):
    i_inj: Any
    sigma_s: Any        # scalar, or None when the parameter rg.sigma_s is used
    alpha_mlr: Any
    theta_mlr: Any
    sens_sens: Any


def _sched(v):
    return field(default_factory=lambda: Schedule.constant(v))


@dataclass(frozen=True)
class MLRConfig:
    """Schedules of the MLR signals; ``f_inj`` [Hz] is the frequency of the injected sine."""

    i_inj: Schedule = _sched(0.0)
    sigma_s: Schedule | None = None
    alpha_mlr: Schedule = _sched(1.0)
    theta_mlr: Schedule = _sched(0.0)
    sens_sens: Schedule = _sched(1.0)
    f_inj: float = 1.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "MLRConfig":
        """Build from a config table, e.g. ``{"theta_mlr": [[0, 0], [3, 5], [7, 0]]}``;
        ``"sigma_s"`` may be a number (constant override) or a schedule."""
        d = dict(d or {})
        known = {"i_inj", "sigma_s", "alpha_mlr", "theta_mlr", "sens_sens", "f_inj", "mode"}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown mlr keys {sorted(unknown)}; known: {sorted(known)}")
        mode = d.pop("mode", "step")
        kw = {}
        for k, v in d.items():
            if k == "f_inj":
                kw[k] = float(v)
            elif v is not None:
                kw[k] = Schedule.from_config(v, mode)
        return cls(**kw)

    def with_sigma_s(self, sigma_s: float) -> "MLRConfig":
        """Constant sigma_s for every CPG, replacing any schedule (config key ``mlr.sigma_s``)."""
        return replace(self, sigma_s=Schedule.constant(sigma_s))

    def __call__(self, t) -> MLRSignals:
        return MLRSignals(self.i_inj(t), None if self.sigma_s is None else self.sigma_s(t),
                          self.alpha_mlr(t), self.theta_mlr(t), self.sens_sens(t))


# -- thesis scenarios -----------------------------------------------------------------------
def freezing_of_gait(t_on: float = 3.0, t_off: float = 7.0, theta: float = 5.0, **kw) -> MLRConfig:
    """§5.3.3: theta_MLR = 5 between 3 s and 7 s clamps PF (and MN) output; RG keeps going."""
    return MLRConfig(theta_mlr=Schedule((0.0, t_on, t_off), (0.0, theta, 0.0)), **kw)


def gait_initiation(t_release: float = 1.4, theta_hold: float = 5.0,
                    sens_stand: float = 1.0, sens_walk: float = 0.2, **kw) -> MLRConfig:
    """§5.4: at start the reflex (balance) controller is active and the CPGs are clamped;
    at ``t_release`` (1.4 s in Fig. 5.30) theta_MLR releases the CPGs and sens_sens drops
    to inhibit the reflexes. ``sens_walk = 0.2`` is our choice (the thesis gives no value)."""
    return MLRConfig(theta_mlr=Schedule((0.0, t_release), (theta_hold, 0.0)),
                     sens_sens=Schedule((0.0, t_release), (sens_stand, sens_walk)), **kw)


def sigma_step_single_joint(t_change: float = 30.0, before: float = 75.0, after: float = 21.0,
                            **kw) -> MLRConfig:
    """§5.1.2: sigma_s 75 (0.6 Hz) -> 21 (0.3 Hz) at 30 s."""
    return MLRConfig(sigma_s=Schedule((0.0, t_change), (before, after)), **kw)


def sigma_square_joint6(**kw) -> MLRConfig:
    """§5.2.2, Fig. 5.9: sigma_s 30, 50 from 10 s, back to 30 at 20 s."""
    return MLRConfig(sigma_s=Schedule((0.0, 10.0, 20.0), (30.0, 50.0, 30.0)), **kw)
