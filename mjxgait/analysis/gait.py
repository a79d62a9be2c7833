"""Batched gait events and gait parameters (thesis §4.1, the symmetric 10-event cycle).

Inputs are ``Trajectory`` arrays (``mjxgait.core.types``) with the batch leading, then time:
``grf_heel``/``grf_toe`` (B, T, 2) [BW], ``joint_angle`` (B, T, 6), ``trunk_angle`` (B, T),
``pelvis_pos`` (B, T, 2), ``alive`` (B, T). Everything is fixed-shape (at most K events of
each type, with a validity mask), jit- and vmap-safe, no Python loop over the batch.

Event definitions (right leg leads; index i = first sample at which the condition holds,
so a detected event is at most one sample late; events only where ``alive``):

=====  ======================================================================
IC     right foot contact (heel + toe > threshold) starts
OTO    left foot contact ends (opposite toe off)
FA2    left ankle passes the right one going forward while the left foot is off the ground
HR     right heel force drops below threshold while the right toe is loaded
OTV    left shank passes the vertical going forward while the left foot is in swing
OIC    left foot contact starts
TO     right foot contact ends
FA     right ankle passes the left one going forward during right swing (feet adjacent)
OHR    left heel rise
TV     right shank passes the vertical going forward during right swing (tibia vertical)
=====  ======================================================================

Ankle positions come from planar forward kinematics relative to the hip with the H0918
segment lengths (thigh 0.396 m = 0.17 + 0.226, shank 0.430 m = 0.1867 + 0.2433):
thigh angle from the vertical (distal end forward > 0) = hip - trunk_angle (torso and
pelvis are welded, trunk lean tilts the pelvis), shank angle = thigh angle + knee.
Contact chatter can be filtered with ``debounce_s`` (off by default).

The chatter-proof measures of mjxgait issue 12 (heel strike = loaded onset after >= 0.2 s
unloaded, with hysteresis; stance, double support, flight, onsets per stride, foot and
harness load, vGRF peaks, knee / ankle / trunk measures, curves vs the human reference
aligned at heel strike) live in :mod:`mjxgait.analysis.gait_events`, :mod:`mjxgait.analysis.gait_measures`
and :mod:`mjxgait.analysis.gait_summary`; they are re-exported here (``gait_measures``,
``summarise_gait``, ``acceptance``, ...).
"""
from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from mjxgait.body.model import body_facts
from mjxgait.core.types import Trajectory
from mjxgait.analysis.gait_events import foot_events, hysteresis, stance_mask  # noqa: F401 (re-export)
from mjxgait.analysis.gait_measures import (LEG_LENGTH_M, GaitMeasures, gait_measures,  # noqa: F401
                            measures_from_trajectory, reference_curves)
from mjxgait.analysis.gait_summary import BANDS, acceptance, gait_dict, leg_length_m, summarise_gait  # noqa: F401

EVENT_NAMES: tuple[str, ...] = ("IC", "OTO", "FA2", "HR", "OTV", "OIC", "TO", "FA", "OHR", "TV")
#: thigh and shank length [m] of the gait2d model (0.396, 0.43; models/gait2d.xml)
THIGH_M, SHANK_M = body_facts().thigh, body_facts().shank


class GaitEvents(NamedTuple):
    """index (B, 10, K) int32 sample index (T where invalid); time (B, 10, K) [s] (inf where
    invalid); valid (B, 10, K) bool; count (B, 10) events found (may exceed K). Axis 1 in
    ``EVENT_NAMES`` order."""

    index: jax.Array
    time: jax.Array
    valid: jax.Array
    count: jax.Array


class GaitParams(NamedTuple):
    """Per candidate (B,) unless noted; NaN where no complete stride was found.

    period_s, stride_length_m, speed_m_s (stride length / period), cadence_steps_min
    (120 / period), double_support (fraction of time both feet loaded over complete
    strides), step_asymmetry (|1 - 2 f|, f = phase of OIC in the stride; 0 = symmetric),
    n_strides (int), event_phase (B, 10) mean phase of each event in the stride [0, 1),
    distance_m (pelvis x travelled until the last alive sample), fall_time_s (time of the
    first non-alive sample, inf if none).
    """

    period_s: jax.Array
    stride_length_m: jax.Array
    speed_m_s: jax.Array
    cadence_steps_min: jax.Array
    double_support: jax.Array
    step_asymmetry: jax.Array
    n_strides: jax.Array
    event_phase: jax.Array
    distance_m: jax.Array
    fall_time_s: jax.Array


def first_k(e: jax.Array, k: int) -> jax.Array:
    """Indices of the first ``k`` True entries of a 1-D bool array (T,) -> (k,), fill T."""
    n = e.shape[0]
    pos = jnp.cumsum(e) - 1
    return jnp.full((k,), n, jnp.int32).at[jnp.where(e, pos, k)].set(
        jnp.arange(n, dtype=jnp.int32), mode="drop")


def _rise(c: jax.Array) -> jax.Array:
    """c (T, ...) bool -> (T, ...) True where c becomes True along time (never at sample 0)."""
    return jnp.concatenate([jnp.zeros_like(c[:1]), c[1:] & ~c[:-1]], axis=0)


def _morph(c: jax.Array, h: int, erode: bool) -> jax.Array:
    """Binary erosion/dilation of c (T, n) along time with a (2h+1)-sample window
    (edge-replicated), fixed shape."""
    T = c.shape[0]
    cp = jnp.concatenate([jnp.repeat(c[:1], h, 0), c, jnp.repeat(c[-1:], h, 0)], 0).astype(jnp.int32)
    cs = jnp.concatenate([jnp.zeros_like(cp[:1]), jnp.cumsum(cp, 0)], 0)
    cnt = cs[2 * h + 1:2 * h + 1 + T] - cs[:T]
    return cnt == 2 * h + 1 if erode else cnt > 0


def debounce(c: jax.Array, h: int) -> jax.Array:
    """Remove contact gaps and blips shorter than about 2h+1 samples (closing, then opening);
    edges of longer segments are kept exactly. Closing comes first so that a touch-down
    bounce (touch, short lift, stance) counts as one contact from the first touch; blips
    closer together than the window merge and survive. c (T, n) bool; h = 0: identity."""
    if h <= 0:
        return c
    c = _morph(_morph(c, h, False), h, True)        # closing: fill short gaps
    return _morph(_morph(c, h, True), h, False)     # opening: drop short blips


def _leg_geometry(joint_angle: jax.Array, trunk_angle: jax.Array, thigh: float,
                  shank: float) -> tuple[jax.Array, jax.Array]:
    """joint_angle (T, 6) [rad], trunk_angle (T,) [rad], thigh/shank [m] -> ankle x rel. hip (T, 2) [m] and shank angle from vertical (T, 2) [rad], [r, l]."""
    hip, knee = joint_angle[:, jnp.array([0, 3])], joint_angle[:, jnp.array([1, 4])]
    th = hip - trunk_angle[:, None]
    sh = th + knee
    return thigh * jnp.sin(th) + shank * jnp.sin(sh), sh


def _events_one(grf_heel: jax.Array, grf_toe: jax.Array, joint_angle: jax.Array, trunk_angle: jax.Array,
                alive: jax.Array, threshold: float, k: int, thigh: float, shank: float,
                h: int) -> tuple[jax.Array, jax.Array]:
    """One candidate: grf_heel/grf_toe (T, 2) [BW], joint_angle (T, 6), trunk_angle (T,),
    alive (T,) -> (first k sample indices of each event (10, k), event counts (10,))."""
    contact = debounce((grf_heel + grf_toe) > threshold, h)            # (T, 2)
    heel, toe = debounce(grf_heel > threshold, h), debounce(grf_toe > threshold, h)
    ax, sh = _leg_geometry(joint_angle, trunk_angle, thigh, shank)
    swing = ~contact
    ahead = ax[:, 0] > ax[:, 1]                                         # right ankle in front
    hr = _rise(~heel) & toe                                             # (T, 2)
    tv = _rise(sh > 0) & swing
    e = jnp.stack([
        _rise(contact[:, 0]),                # IC
        _rise(~contact[:, 1]),               # OTO
        _rise(~ahead) & swing[:, 1],         # FA2 (left passes right)
        hr[:, 0],                            # HR
        tv[:, 1],                            # OTV
        _rise(contact[:, 1]),                # OIC
        _rise(~contact[:, 0]),               # TO
        _rise(ahead) & swing[:, 0],          # FA
        hr[:, 1],                            # OHR
        tv[:, 0],                            # TV
    ]) & alive[None, :]                                                 # (10, T)
    return jax.vmap(lambda x: first_k(x, k))(e), jnp.sum(e, -1)


def gait_events(grf_heel: ArrayLike, grf_toe: ArrayLike, joint_angle: ArrayLike, trunk_angle: ArrayLike,
                alive: ArrayLike, dt: float, *,
                threshold: float = 0.02, max_events: int = 32, t_start: float | None = None,
                thigh: float = THIGH_M, shank: float = SHANK_M, debounce_s: float = 0.0) -> GaitEvents:
    """The 10 events of §4.1 for a batch; shapes in the module doc. ``threshold`` [BW] is
    the contact force level; sample i is at ``t_start + i dt`` (default t_start = dt, as
    in ``Trajectory``). ``debounce_s`` > 0 removes contact chatter (gaps / blips shorter
    than about debounce_s) before edge detection, e.g. 0.03 for bouncy contacts."""
    h = int(round(debounce_s / dt / 2))
    t_start = dt if t_start is None else t_start
    alive = jnp.asarray(alive, bool)
    T = alive.shape[-1]
    f = jax.vmap(lambda *a: _events_one(*a, threshold, max_events, thigh, shank, h))
    idx, cnt = f(jnp.asarray(grf_heel), jnp.asarray(grf_toe), jnp.asarray(joint_angle),
                 jnp.asarray(trunk_angle), alive)
    valid = idx < T
    return GaitEvents(idx, jnp.where(valid, t_start + idx * dt, jnp.inf), valid, cnt)


def _time_grid(traj: Trajectory, dt: float | None, t_start: float | None) -> tuple[float, float]:
    """dt and t_start from ``traj.t`` unless given (pass them explicitly under jit)."""
    if dt is None or t_start is None:
        t = traj.t if traj.t.ndim == 1 else traj.t[0]
        dt = float(t[1] - t[0]) if dt is None else dt
        t_start = float(t[0]) if t_start is None else t_start
    return float(dt), float(t_start)


def events_from_trajectory(traj: Trajectory, dt: float | None = None, t_start: float | None = None,
                           **kw: Any) -> GaitEvents:
    """:func:`gait_events` on a batched ``Trajectory``."""
    dt, t_start = _time_grid(traj, dt, t_start)
    return gait_events(traj.grf_heel, traj.grf_toe, traj.joint_angle, traj.trunk_angle,
                       traj.alive, dt, t_start=t_start, **kw)


def distance_before_fall(pelvis_x: jax.Array, alive: ArrayLike) -> tuple[jax.Array, jax.Array]:
    """pelvis_x, alive (B, T) -> (distance [m] from sample 0 to the last alive sample
    (0 if never alive), index of the last alive sample (-1 if none))."""
    alive = jnp.asarray(alive, bool)
    T = alive.shape[-1]
    any_alive = jnp.any(alive, -1)
    last = T - 1 - jnp.argmax(alive[:, ::-1], -1)
    x_last = jnp.take_along_axis(pelvis_x, last[:, None], -1)[:, 0]
    d = jnp.where(any_alive, x_last - pelvis_x[:, 0], 0.0)
    return jnp.where(jnp.isfinite(d), d, 0.0), jnp.where(any_alive, last, -1)


def _masked_mean(x: jax.Array, m: jax.Array, axis: int = -1) -> jax.Array:
    """Mean of x where m along ``axis``; NaN where m has no True."""
    n = jnp.sum(m, axis)
    return jnp.where(n > 0, jnp.sum(jnp.where(m, x, 0.0), axis) / jnp.maximum(n, 1), jnp.nan)


def gait_parameters(ev: GaitEvents, grf_heel: jax.Array, grf_toe: jax.Array, pelvis_pos: jax.Array,
                    alive: ArrayLike, dt: float, *,
                    skip_s: float = 0.0, threshold: float = 0.02,
                    t_start: float | None = None) -> GaitParams:
    """Stride statistics from consecutive right ICs (both at t >= skip_s) -> GaitParams.
    ev from :func:`gait_events`; grf_heel/grf_toe (B, T, 2) [BW], pelvis_pos (B, T, 2) [m],
    alive (B, T); dt, skip_s, t_start [s]; threshold [BW]."""
    t_start = dt if t_start is None else t_start
    alive = jnp.asarray(alive, bool)
    B, T = alive.shape
    ic_i, ic_t, ic_v = ev.index[:, 0], ev.time[:, 0], ev.valid[:, 0] & (ev.time[:, 0] >= skip_s)
    s_ok = ic_v[:, :-1] & ic_v[:, 1:]                                   # (B, K-1) strides
    t0, t1 = ic_t[:, :-1], ic_t[:, 1:]
    per = jnp.where(s_ok, t1 - t0, jnp.nan)
    px = pelvis_pos[..., 0]
    gx = lambda i: jnp.take_along_axis(px, jnp.clip(i, 0, T - 1), -1)  # noqa: E731
    length = gx(ic_i[:, 1:]) - gx(ic_i[:, :-1])
    period, slen = _masked_mean(per, s_ok), _masked_mean(length, s_ok)
    # phase of every event type inside every stride: first event in [IC_k, IC_k+1)
    et = ev.time                                                        # (B, 10, K)
    inside = (et[:, :, None, :] >= t0[:, None, :, None]) & (et[:, :, None, :] < t1[:, None, :, None])
    first = jnp.min(jnp.where(inside, et[:, :, None, :], jnp.inf), -1)  # (B, 10, K-1)
    ph = (first - t0[:, None]) / (t1 - t0)[:, None]
    ph_ok = s_ok[:, None] & jnp.isfinite(first)
    event_phase = _masked_mean(ph, ph_ok)                               # (B, 10)
    f_oic = jnp.where(ph_ok[:, 5], ph[:, 5], jnp.nan)
    asym = _masked_mean(jnp.abs(1 - 2 * f_oic), ph_ok[:, 5])
    # double support over complete strides
    ts = t_start + dt * jnp.arange(T)
    start = jnp.min(jnp.where(s_ok, t0, jnp.inf), -1)
    end = jnp.max(jnp.where(s_ok, t1, -jnp.inf), -1)
    win = (ts[None] >= start[:, None]) & (ts[None] < end[:, None]) & alive
    both = jnp.all((grf_heel + grf_toe) > threshold, -1)
    dsup = _masked_mean(both.astype(jnp.float32), win)
    dist, _ = distance_before_fall(px, alive)
    fell = ~jnp.all(alive, -1)
    fall_t = jnp.where(fell, t_start + dt * jnp.argmax(~alive, -1), jnp.inf)
    return GaitParams(period, slen, slen / period, 120.0 / period, dsup, asym,
                      jnp.sum(s_ok, -1), event_phase, dist, fall_t)


@partial(jax.jit, static_argnames=("dt", "t_start", "skip_s", "threshold", "max_events", "debounce_s"))
def _analyse(grf_heel: jax.Array, grf_toe: jax.Array, joint_angle: jax.Array, trunk_angle: jax.Array,
             pelvis_pos: jax.Array, alive: jax.Array, *, dt: float, t_start: float, skip_s: float,
             threshold: float, max_events: int, debounce_s: float) -> tuple[GaitEvents, GaitParams]:
    ev = gait_events(grf_heel, grf_toe, joint_angle, trunk_angle, alive, dt, threshold=threshold,
                     max_events=max_events, t_start=t_start, debounce_s=debounce_s)
    return ev, gait_parameters(ev, grf_heel, grf_toe, pelvis_pos, alive, dt, skip_s=skip_s,
                               threshold=threshold, t_start=t_start)


def analyse_trajectory(traj: Trajectory, *, skip_s: float = 0.0, threshold: float = 0.02,
                       max_events: int = 32, dt: float | None = None, t_start: float | None = None,
                       debounce_s: float = 0.0) -> tuple[GaitEvents, GaitParams]:
    """Events and parameters of a batched ``Trajectory`` -> (GaitEvents, GaitParams).
    Jitted (static dt, t_start, skip_s, threshold, max_events); pass ``dt`` and ``t_start``
    explicitly when calling it inside your own jit."""
    dt, t0 = _time_grid(traj, dt, t_start)
    return _analyse(traj.grf_heel, traj.grf_toe, traj.joint_angle, traj.trunk_angle,
                    traj.pelvis_pos, traj.alive, dt=dt, t_start=t0, skip_s=float(skip_s),
                    threshold=float(threshold), max_events=int(max_events),
                    debounce_s=float(debounce_s))
