"""Objectives of thesis §4.3.2 and their weighted composite, on batched ``Trajectory``.

SIGN CONVENTION: every *fitness* returned here is "higher is better" (the optimiser
maximises it). Individual terms keep their natural units and sign (distance in m, work in
J, similarity in [0, 1]); the thesis's own ``optimval = -100 D + W`` is lower-is-better
and is returned as such by :func:`optimval`; the term ``"optimval"`` in :func:`evaluate`
is its negation ``100 D - W`` so that it, too, is higher-is-better.

The terms are one dictionary, :data:`TERMS`: name -> :class:`Term` (a function of the
:class:`Inputs` of one evaluation, returning (B,)), as mujoco_playground keeps its reward
terms. The weights come from the config, ``objective.weights`` ({term: weight}, e.g.
``{"xcorr": 1.0, "distance": 0.1, "work": -1e-4}``); ``fitness = sum_k w_k term_k``. A term
function reads its settings from the objective config section ``x.o`` (``x.o.skip_s``,
``x.o.n_shifts``, ``x.o.speed_band``, ...; no defaults of its own) and the intermediate
results that :class:`Inputs` computes once per evaluation (``x.distance``, ``x.xcorr``, ...).
Adding a term is one function plus one entry::

    def knee_flexion(x: Inputs) -> jax.Array:        # (B,), higher is better
        return -jnp.mean(x.traj.joint_angle[..., 1], -1)

    TERMS["knee_flexion"] = Term(knee_flexion)     # then objective.weights.knee_flexion = 0.1

or, from a module of its own, one line in :data:`TERMS`: ``"knee_flexion":
Term("mjxgait.analysis.knee_term:knee_flexion")`` (docs/extending.md).

Terms (each (B,)); every term is computed and reported, weighted or not, except those
with ``always=False`` (computed only when weighted) and those whose inputs are missing:

============== ====================================================================
xcorr          §4.4 similarity in [0, 1] (``mjxgait.analysis.score``) vs the human reference
distance       pelvis x travelled until the fall (last alive sample) [m]      (§4.3.2.1)
speed          distance / whole simulated duration [m/s] (falls lower it)
work           positive muscle work sum_t sum_m max(0, P) dt while alive [J] (§4.3.2.2)
optimval       100 D - W  (= -thesis optimval)
alive          fraction of samples alive [0, 1]
speed_target   -|speed - objective.target_speed| [m/s] (0 = on target)
period_target  -|xcorr period - the reference's stride time| [s]
joint_rmse     -RMS error [rad] of the joint angles against the reference cycle laid at the
               xcorr's best period and phase (alive samples after skip_s): the amplitude
               and offset that the normalised §4.4 criterion ignores (our addition; needs
               joints among the xcorr signals)
grf_rmse       -RMS error [BW] of the vertical GRF (heel + toe, both feet) against the
               reference cycle at the same period and phase: penalises a body carried by
               the harness (unloaded feet) and impact spikes (our addition; needs GRF in
               the cross-correlation signals, ``objective.signals = "joints+grf"``)
foot_load      -|mean total vertical GRF [BW] over alive samples after skip_s -
               objective.target_foot_load| (0.8 with the default harness, which carries
               ~20 % of body weight at the standing pose, 1.0 without; our addition)
speed_band, effort, grf_excess, limit, trunk, cot
               physiological costs of :mod:`mjxgait.analysis.gait.costs` (after SCONE's gait
               measures; ``limit`` needs ``joint_range``, ``cot`` (= -gross metabolic cost
               of transport [J/kg/m], Bhargava 2004, :mod:`mjxgait.body.metabolics`) a
               metabolic record)
stance, hs_corr
               event terms of :func:`mjxgait.analysis.gait.costs.event_terms` (chatter-proof
               events; ``always=False``)
============== ====================================================================

``terms["fell"]`` (1 where the candidate fell) is reported too. A candidate whose fitness
is not finite (NaN blow-up) gets ``fail_fitness`` so it never poisons the optimiser.
"""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from mjxgait.analysis import score
from mjxgait.analysis.gait import costs as gait_costs
from mjxgait.analysis.gait.measures import reference_curves
from mjxgait.analysis.gait.ops import distance_before_fall, masked_mean
from mjxgait.analysis.reference import Reference, periodic_interp
from mjxgait.core.resolve import resolve
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES, Trajectory

GRF_NAMES = ("grf.vertical_r", "grf.vertical_l")


def _dt(traj: Trajectory, dt: float | None) -> float:
    if dt is not None:
        return float(dt)
    t = traj.t if traj.t.ndim == 1 else traj.t[0]
    return float(t[1] - t[0])


def trajectory_signals(traj: Trajectory, names: Sequence[str], emg_source: str = "activation") -> jax.Array:
    """Stack named signals of a batched Trajectory -> (B, S, T). Names: JOINT_NAMES
    ("hip_r", ...) [rad]; "emg.<muscle>" -> ``traj.activation`` (or ``excitation``);
    "grf.vertical_r"/"_l" -> heel + toe [BW]; "trunk" -> trunk_angle [rad]."""
    if emg_source not in ("activation", "excitation"):
        raise ValueError(f"emg_source must be 'activation' or 'excitation', got {emg_source!r}")
    emg = getattr(traj, emg_source)
    out = []
    for n in names:
        if n in JOINT_NAMES:
            out.append(traj.joint_angle[..., JOINT_NAMES.index(n)])
        elif n.startswith("emg.") and n[4:] in MUSCLE_NAMES:
            out.append(emg[..., MUSCLE_NAMES.index(n[4:])])
        elif n in GRF_NAMES:
            s = 0 if n.endswith("_r") else 1
            out.append(traj.grf_heel[..., s] + traj.grf_toe[..., s])
        elif n == "trunk":
            out.append(traj.trunk_angle)
        else:
            raise ValueError(f"unknown signal name {n!r}")
    return jnp.stack(out, axis=-2)


def distance_walked(traj: Trajectory) -> jax.Array:
    """(B,) pelvis x from the first to the last alive sample [m] (§4.3.2.1)."""
    return distance_before_fall(traj.pelvis_pos[..., 0], traj.alive)[0]


def mean_speed(traj: Trajectory, dt: float | None = None) -> jax.Array:
    """(B,) distance walked / whole duration T dt [m/s]."""
    return distance_walked(traj) / (traj.alive.shape[-1] * _dt(traj, dt))


def positive_work(traj: Trajectory, dt: float | None = None) -> jax.Array:
    """(B,) W = sum_t sum_m max(0, P_m(t)) dt over alive samples [J] (§4.3.2.2)."""
    p = jnp.where(jnp.isfinite(traj.muscle_power), traj.muscle_power, 0.0)
    pos = jnp.sum(jnp.maximum(p, 0.0), -1) * traj.alive
    return jnp.sum(pos, -1) * _dt(traj, dt)


def optimval(traj: Trajectory, dt: float | None = None) -> jax.Array:
    """(B,) the thesis's optimval = -100 D + W (LOWER is better, §4.3.2.2)."""
    return -100.0 * distance_walked(traj) + positive_work(traj, dt)


def xcorr_terms(traj: Trajectory, reference: Reference | ArrayLike, *, signals: Sequence[str],
                periods: Sequence[float], n_shifts: int, skip_s: float, dt: float | None = None,
                weights: ArrayLike | None = None, emg_source: str = "activation",
                smooth_temperature: float | None = None, chunk_size: int = 256) -> tuple:
    """§4.4 criterion of a Trajectory against ``reference`` (a Reference, restricted here to
    ``signals``, or its (S, n_ref) mean curves) -> XcorrResult (hard max) or the smooth
    tuple when ``smooth_temperature`` is given. ``periods`` (P,) [s], ``n_shifts`` and
    ``skip_s`` [s] are the config's (``objective``). Time of sample 0 is taken from the
    Trajectory convention (t = dt), alive samples only."""
    dt = _dt(traj, dt)
    if isinstance(reference, Reference):
        reference = reference.select(list(signals))
    sig = trajectory_signals(traj, signals, emg_source)
    kw = dict(skip_s=skip_s, weights=weights, alive=traj.alive, t_start=dt, chunk_size=chunk_size)
    if smooth_temperature is not None:
        return score.xcorr_smooth(sig, reference, dt, jnp.asarray(periods), n_shifts,
                                  smooth_temperature, **kw)
    return score.xcorr_full(sig, reference, dt, jnp.asarray(periods), n_shifts, **kw)


def pattern_rmse(traj: Trajectory, reference: Reference | ArrayLike, names: Sequence[str], period: ArrayLike,
                 phase: ArrayLike, *, dt: float, skip_s: float = 0.0) -> jax.Array:
    """(B,) RMS difference [signal units] between the named signals and the reference cycle
    placed at each candidate's ``period`` (B,) [s] and ``phase`` (B,) [s] (the xcorr
    convention: reference phase 0 at t = phase), over alive samples with t >= skip_s."""
    ref = reference.select(list(names)).mean if isinstance(reference, Reference) else reference
    ref = jnp.asarray(ref, jnp.float32)
    sig = trajectory_signals(traj, names)                                   # (B, S, T)
    t = dt * (1 + jnp.arange(sig.shape[-1], dtype=jnp.float32))
    period = jnp.maximum(jnp.asarray(period, jnp.float32), 1e-3)
    ph = (t[None, :] - jnp.asarray(phase, jnp.float32)[:, None]) / period[:, None]     # (B, T)
    pat = jax.vmap(lambda p: periodic_interp(ref, p))(ph)                   # (B, S, T)
    m = gait_costs.sample_mask(traj, skip_s, dt)                            # (B, T)
    err2 = jnp.mean((sig - pat) ** 2, axis=1)
    return jnp.sqrt(jnp.sum(err2 * m, -1) / jnp.maximum(jnp.sum(m, -1), 1.0))


def foot_load(traj: Trajectory, skip_s: float, dt: float | None = None) -> jax.Array:
    """(B,) mean total vertical GRF (heel + toe, both feet) [BW] over alive samples with
    t >= skip_s (0 when no such sample)."""
    dt = _dt(traj, dt)
    g = jnp.sum(traj.grf_heel + traj.grf_toe, -1)                           # (B, T)
    return masked_mean(g, gait_costs.sample_mask(traj, skip_s, dt))


# ------------------------------------------------------------------------ the term table
@dataclasses.dataclass(frozen=True, eq=False)
class Inputs:
    """What the term functions read. traj: batched Trajectory (B, T, ...); o: the objective
    config section (``weights``, ``skip_s``, ``n_shifts``, ``target_speed``,
    ``target_foot_load``, ``speed_band``, ``grf_threshold``, ``trunk_target``); dt [s];
    reference: the human :class:`~mjxgait.analysis.reference.Reference`; signals, periods
    (P,) [s]: the xcorr signals and period grid; skip_s [s]: scored window start (o.skip_s
    unless overridden); smooth_temperature: smooth xcorr (None: hard max); joint_range
    (6, 2) [rad] or None; body_mass [kg]. The properties are computed once, when a term
    first asks."""

    traj: Trajectory
    o: Any
    dt: float
    reference: Reference
    signals: tuple[str, ...]
    periods: tuple[float, ...]
    skip_s: float
    smooth_temperature: float | None
    joint_range: ArrayLike | None
    body_mass: float

    @functools.cached_property
    def distance(self) -> jax.Array:
        return distance_walked(self.traj)

    @functools.cached_property
    def speed(self) -> jax.Array:
        return self.distance / (self.traj.alive.shape[-1] * self.dt)

    @functools.cached_property
    def work(self) -> jax.Array:
        return positive_work(self.traj, self.dt)

    @functools.cached_property
    def mask(self) -> jax.Array:
        return gait_costs.sample_mask(self.traj, self.skip_s, self.dt)

    @functools.cached_property
    def xcorr(self) -> tuple:
        """(similarity, period, phase, ...) of :func:`xcorr_terms`."""
        return xcorr_terms(self.traj, self.reference, signals=self.signals, periods=self.periods,
                           n_shifts=self.o.n_shifts, skip_s=self.skip_s, dt=self.dt,
                           smooth_temperature=self.smooth_temperature)

    @functools.cached_property
    def events(self) -> dict[str, jax.Array]:
        return gait_costs.event_terms(self.traj, reference_curves(self.reference), skip_s=self.skip_s,
                                      dt=self.dt)

    def rmse(self, group: tuple[str, ...]) -> jax.Array | None:
        """-:func:`pattern_rmse` of the xcorr signals in ``group`` (None if there are none)."""
        names = [n for n in self.signals if n in group]
        if not names:
            return None
        return -pattern_rmse(self.traj, self.reference, names, self.xcorr[1], self.xcorr[2],
                             dt=self.dt, skip_s=self.skip_s)


class Term(NamedTuple):
    """fn: Inputs -> (B,) (higher is better) or None where its inputs are missing, or its
    location ``"package.module:function"`` (imported on first use,
    :func:`mjxgait.core.resolve.resolve`); always: computed and reported at weight 0 too
    (False for costly terms: only when weighted)."""

    fn: Callable[[Inputs], jax.Array | None] | str
    always: bool = True


def _period_target(x: Inputs) -> jax.Array:
    return -jnp.abs(x.xcorr[1] - float(x.reference.stride_time_s))


def _cost_of_transport(x: Inputs) -> jax.Array | None:
    if getattr(x.traj, "metabolic_energy", None) is None:
        return None
    return gait_costs.cost_of_transport(x.traj, x.skip_s, x.dt, x.body_mass)


def _limit(x: Inputs) -> jax.Array | None:
    return None if x.joint_range is None else gait_costs.limit_engagement(x.traj, x.mask, x.joint_range)


#: name -> Term; ``objective.weights`` may name any of these (module docstring)
TERMS: dict[str, Term] = {
    "xcorr": Term(lambda x: x.xcorr[0]),
    "distance": Term(lambda x: x.distance),
    "speed": Term(lambda x: x.speed),
    "work": Term(lambda x: x.work),
    "optimval": Term(lambda x: 100.0 * x.distance - x.work),
    "alive": Term(lambda x: jnp.mean(x.traj.alive.astype(jnp.float32), -1)),
    "speed_target": Term(lambda x: -jnp.abs(x.speed - x.o.target_speed)),
    "period_target": Term(_period_target),
    "joint_rmse": Term(lambda x: x.rmse(JOINT_NAMES)),
    "grf_rmse": Term(lambda x: x.rmse(GRF_NAMES)),
    "foot_load": Term(lambda x: -jnp.abs(foot_load(x.traj, x.skip_s, x.dt) - x.o.target_foot_load)),
    "speed_band": Term(lambda x: gait_costs.speed_band(x.speed, *tuple(x.o.speed_band))),
    "effort": Term(lambda x: gait_costs.effort(x.traj, x.mask)),
    "grf_excess": Term(lambda x: gait_costs.grf_excess(x.traj, x.mask, x.o.grf_threshold)),
    "trunk": Term(lambda x: gait_costs.trunk_rms(x.traj, x.mask, x.o.trunk_target)),
    "cot": Term(_cost_of_transport),
    "limit": Term(_limit),
    "stance": Term(lambda x: x.events["stance"], always=False),
    "hs_corr": Term(lambda x: x.events["hs_corr"], always=False),
}


class ObjectiveRows(NamedTuple):
    """Per-candidate objective settings (:func:`evaluate`'s ``rows``): ``weights`` {term: (B,)}
    (a term absent or float 0 is not computed), ``target_speed (B,)`` [m/s], ``speed_band
    (B, 2)`` [m/s]. A pytree: it travels through jit and batching."""

    weights: dict
    target_speed: jax.Array
    speed_band: jax.Array


class _RowObjective:
    """The objective section ``o`` seen through :class:`ObjectiveRows`: ``target_speed`` and
    ``speed_band`` per candidate (``speed_band`` as the pair ``(lo (B,), hi (B,))``)."""

    def __init__(self, o, rows: ObjectiveRows):
        self._o, self.target_speed = o, rows.target_speed
        self.speed_band = (rows.speed_band[:, 0], rows.speed_band[:, 1])
        self.weights = rows.weights

    def __getattr__(self, name):
        return getattr(self._o, name)


def evaluate(traj: Trajectory, o: Any, *, dt: float, reference: Reference, signals: Sequence[str],
             periods: Sequence[float], body_mass: float, joint_range: ArrayLike | None = None,
             skip_s: float | None = None, smooth_temperature: float | None = None,
             fail_fitness: float = -1e6, rows: Any = None) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Weighted composite fitness (higher = better) and every term separately.

    ``o``: the objective config section (weights and settings, :class:`Inputs`); ``skip_s``
    overrides ``o.skip_s`` (partial trajectories of :mod:`mjxgait.search.fidelity`); the
    other arguments as in :class:`Inputs`. ``rows``: per-candidate objective settings
    (:class:`ObjectiveRows`: weights {term: (B,)}, target_speed (B,), speed_band (B, 2)) that
    replace ``o``'s (the islands of a portfolio, each with its own objective, in one batch).
    Returns ``(fitness (B,), terms)`` where ``terms`` maps each computed term name (module
    docstring) to a (B,) array, plus ``"fell"``.
    """
    if rows is not None:
        o = _RowObjective(o, rows)
        weights = dict(rows.weights)
    else:
        weights = {k: float(v) for k, v in o.weights.items()}
    unknown = set(weights) - set(TERMS)
    if unknown:
        raise ValueError(f"unknown objective terms {sorted(unknown)}; known: {list(TERMS)}")
    nonzero = lambda v: v is not None and (not isinstance(v, float) or v != 0.0)    # noqa: E731
    x = Inputs(traj, o, _dt(traj, dt), reference, tuple(signals), tuple(float(p) for p in periods),
               float(o.skip_s if skip_s is None else skip_s), smooth_temperature, joint_range,
               float(body_mass))
    terms = {}
    for name, term in TERMS.items():
        if term.always or nonzero(weights.get(name, 0.0)):
            v = resolve(term.fn)(x)
            if v is not None:
                terms[name] = v
    terms["fell"] = (~jnp.all(traj.alive, -1)).astype(jnp.float32)
    missing = [k for k, v in weights.items() if nonzero(v) and k not in terms]
    if missing:
        raise ValueError(f"objective terms {missing} lack their inputs (joint_rmse: joints and "
                         f"grf_rmse: 'grf' in objective.signals; limit: the joint range; cot: "
                         f"a metabolic record)")
    fit = sum(v * terms[k] for k, v in weights.items() if nonzero(v))
    fit = jnp.zeros_like(x.distance) + fit
    return jnp.where(jnp.isfinite(fit), fit, fail_fitness), terms
