"""Robustness scenarios as data in the batch: every candidate is also scored from other
starts, under pushes and on slopes, in the same batched rollout.

A scenario is one row of :data:`mjxgait.body.sim.SCENARIO_FIELDS` (start speed offset, push
protocol, gravity), so the S scenarios of B candidates are one rollout of ``B * S`` rows
(candidate-major: row ``b * S + s``) of one compiled program, whatever the scenario values.
Row 0 is the nominal run (the config's own start, pushes and slope); ``scenarios.extra``
(a list of tables) adds the others, each key defaulting to the nominal value:

- ``speed_offset`` [m/s]: added to the start's forward pelvis speed (``init_speed`` [m/s]:
  the absolute start speed instead; ``init_speed = 0`` starts from rest);
- ``push_force`` [N], ``push_duration_s``, ``push_start_s``, ``push_interval_s`` [s]: the
  pelvis push protocol of :func:`mjxgait.body.sim.push_force` (SCONE Tutorial 4c: 100 N,
  0.2 s, every 4 s);
- ``slope_deg``: the ground slope (> 0 uphill; gravity tilted as ``load_model(slope_deg=)``);
- ``name``: a label.

The fitness combines the S scores by ``scenarios.reduce`` (:func:`reduce_scores`): the min,
the mean, or ``nominal_weight`` x nominal + (1 - nominal_weight) x the mean of the others.
A candidate that fails (non-finite) in any scenario fails; a fall is a score, not a failure.
An MLR schedule as a scenario is not here yet (it would make ``theta_MLR(t)`` data).
"""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from mjxgait.body.sim import SCENARIO_FIELDS
from mjxgait.core.errors import ConfigError

#: The keys a ``scenarios.extra`` table may hold.
SCENARIO_KEYS = ("name", "speed_offset", "init_speed", "push_force", "push_duration_s", "push_start_s",
                 "push_interval_s", "slope_deg")
#: A ready set: the scenarios of issue 33 (SCONE's pushes, +-0.2 m/s starts, +-2 deg slopes).
ROBUST_SET = ({"name": "push", "push_force": 100.0, "push_duration_s": 0.2, "push_start_s": 2.0,
               "push_interval_s": 4.0},
              {"name": "fast_start", "speed_offset": 0.2}, {"name": "slow_start", "speed_offset": -0.2},
              {"name": "uphill", "slope_deg": 2.0}, {"name": "downhill", "slope_deg": -2.0})


def check_tables(tables) -> None:
    """ConfigError (one line) for a ``scenarios.extra`` entry with an unknown key or a value
    that is not a finite number (``name``: a string) or out of range."""
    for i, t in enumerate(tables):
        for k, v in t.items():
            where = f"scenarios.extra[{i}].{k}"
            if k not in SCENARIO_KEYS:
                raise ConfigError(f"unknown key {where}; allowed: {', '.join(SCENARIO_KEYS)}")
            if k == "name":
                if not isinstance(v, str):
                    raise ConfigError(f"{where} must be a string, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{where} must be a finite number, got {v!r}")
        if "speed_offset" in t and "init_speed" in t:
            raise ConfigError(f"scenarios.extra[{i}]: give speed_offset or init_speed, not both")
        if not -20.0 <= float(t.get("slope_deg", 0.0)) <= 20.0:
            raise ConfigError(f"scenarios.extra[{i}].slope_deg must be in [-20, 20], got {t['slope_deg']}")
        if float(t.get("push_force", 0.0)) < 0 or float(t.get("push_interval_s", 1.0)) <= 0 \
                or float(t.get("push_duration_s", 0.0)) < 0:
            raise ConfigError(f"scenarios.extra[{i}]: push_force and push_duration_s must be >= 0, "
                              f"push_interval_s > 0")


def gravity_of(g: float, slope_deg: float) -> tuple[float, float, float]:
    """Gravity (x, y, z) [m/s^2] of magnitude ``g`` on a slope (``load_model``'s tilt)."""
    s = math.radians(slope_deg)
    return (-g * math.sin(s), 0.0, -g * math.cos(s))


def nominal_row(cfg, gravity) -> dict:
    """The nominal scenario {field: value}: no start offset, the config's pushes
    (``sim.push_*``; force 0 = none) and ``gravity`` (3,) [m/s^2], the model's."""
    s = cfg.sim
    push = (s.push_force, s.push_duration_s, s.push_start_s, s.push_interval_s)
    return dict(zip(SCENARIO_FIELDS, (0.0, *(float(x) for x in push), *(float(x) for x in gravity))))


def scenario_rows(cfg, gravity, start_speed: float) -> tuple[tuple[str, ...], np.ndarray]:
    """``(names (S,), rows (S, len(SCENARIO_FIELDS)) float32)``: the nominal row
    (:func:`nominal_row`), then one per ``scenarios.extra`` table. ``gravity``: the model's
    (3,) [m/s^2] (its slope included); ``start_speed``: the nominal start's forward pelvis
    speed [m/s]."""
    g = float(np.linalg.norm(np.asarray(gravity, np.float64)))
    nominal = nominal_row(cfg, gravity)
    names, rows = ["nominal"], [nominal]
    for i, t in enumerate(cfg.scenarios.extra):
        r = dict(nominal)
        if "init_speed" in t:
            r["speed_offset"] = float(t["init_speed"]) - start_speed
        for k in ("speed_offset", "push_force", "push_duration_s", "push_start_s", "push_interval_s"):
            if k in t:
                r[k] = float(t[k])
        if "slope_deg" in t:
            r["gravity_x"], r["gravity_y"], r["gravity_z"] = gravity_of(g, float(t["slope_deg"]))
        names.append(str(t.get("name", f"extra{i}")))
        rows.append(r)
    return tuple(names), np.asarray([[r[f] for f in SCENARIO_FIELDS] for r in rows], np.float32)


def reduce_scores(fits, failed, how: str = "min", nominal_weight: float = 0.5):
    """(S, B) fitness and failed mask -> (B,) fitness and (B,) failed: ``min`` / ``mean`` over
    the scenarios, or ``weighted`` = w fits[0] + (1 - w) mean(fits[1:]) (w = ``nominal_weight``;
    the mean of all with one scenario). Failed (or non-finite in any scenario) -> NaN."""
    failed = jnp.any(failed, axis=0) | jnp.any(~jnp.isfinite(fits), axis=0)
    f = jnp.where(jnp.isfinite(fits), fits, 0.0)
    if how == "min":
        red = jnp.min(f, axis=0)
    elif how == "mean":
        red = jnp.mean(f, axis=0)
    elif how == "weighted":
        rest = jnp.mean(f[1:], axis=0) if f.shape[0] > 1 else f[0]
        red = nominal_weight * f[0] + (1.0 - nominal_weight) * rest
    else:
        raise ValueError(f"unknown scenario reduction {how!r} (min, mean, weighted)")
    return jnp.where(failed, jnp.nan, red), failed


def reduce_terms(terms: dict, S: int) -> dict:
    """Terms {k: (B * S,)} (candidate-major) -> {k: (B,)} means over the scenarios, and
    ``<k>.nominal`` for the nominal row's ``xcorr``, ``fell`` and ``speed`` where present."""
    out = {k: jnp.mean(v.reshape(-1, S), axis=1) for k, v in terms.items()}
    for k in ("xcorr", "fell", "speed"):
        if k in terms:
            out[f"{k}.nominal"] = terms[k].reshape(-1, S)[:, 0]
    return out
