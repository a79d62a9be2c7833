"""The thesis's own gait-event rule (thesis §4.1, the symmetric 10-event cycle), kept only to
compare with the thesis. Every reported measure and every objective term uses the
chatter-proof events of :mod:`mjxgait.analysis.gait.events` instead; nothing in the reports
calls this module.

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

Ankle positions come from planar forward kinematics relative to the hip with the model's
segment lengths ``thigh`` and ``shank`` [m] (the caller passes them, e.g.
``mjxgait.body.model.segment_lengths``; gait2d: 0.396 and 0.430): thigh angle from the
vertical (distal end forward > 0) = hip - trunk_angle (torso and pelvis are welded, trunk
lean tilts the pelvis), shank angle = thigh angle + knee. Contact chatter can be filtered
with ``debounce_s`` (off by default).
"""
from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from mjxgait.analysis.gait.ops import distance_before_fall, first_k, mean_where, rise
from mjxgait.core.types import Trajectory

EVENT_NAMES: tuple[str, ...] = ("IC", "OTO", "FA2", "HR", "OTV", "OIC", "TO", "FA", "OHR", "TV")


class ThesisEvents(NamedTuple):
    """index (B, 10, K) int32 sample index (T where invalid); time (B, 10, K) [s] (inf where
    invalid); valid (B, 10, K) bool; count (B, 10) events found (may exceed K). Axis 1 in
    ``EVENT_NAMES`` order."""

    index: jax.Array
    time: jax.Array
    valid: jax.Array
    count: jax.Array


class ThesisCycle(NamedTuple):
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
    hr = rise(~heel) & toe                                             # (T, 2)
    tv = rise(sh > 0) & swing
    e = jnp.stack([
        rise(contact[:, 0]),                # IC
        rise(~contact[:, 1]),               # OTO
        rise(~ahead) & swing[:, 1],         # FA2 (left passes right)
        hr[:, 0],                            # HR
        tv[:, 1],                            # OTV
        rise(contact[:, 1]),                # OIC
        rise(~contact[:, 0]),               # TO
        rise(ahead) & swing[:, 0],          # FA
        hr[:, 1],                            # OHR
        tv[:, 0],                            # TV
    ]) & alive[None, :]                                                 # (10, T)
    return jax.vmap(lambda x: first_k(x, k))(e), jnp.sum(e, -1)


def thesis_events(grf_heel: ArrayLike, grf_toe: ArrayLike, joint_angle: ArrayLike, trunk_angle: ArrayLike,
                  alive: ArrayLike, dt: float, *, thigh: float, shank: float,
                  threshold: float = 0.02, max_events: int = 32, t_start: float | None = None,
                  debounce_s: float = 0.0) -> ThesisEvents:
    """The 10 events of §4.1 for a batch; shapes in the module doc; ``thigh``, ``shank``
    segment lengths [m] of the model. ``threshold`` [BW] is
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
    return ThesisEvents(idx, jnp.where(valid, t_start + idx * dt, jnp.inf), valid, cnt)


def _time_grid(traj: Trajectory, dt: float | None, t_start: float | None) -> tuple[float, float]:
    """dt and t_start from ``traj.t`` unless given (pass them explicitly under jit)."""
    if dt is None or t_start is None:
        t = traj.t if traj.t.ndim == 1 else traj.t[0]
        dt = float(t[1] - t[0]) if dt is None else dt
        t_start = float(t[0]) if t_start is None else t_start
    return float(dt), float(t_start)


def thesis_parameters(ev: ThesisEvents, grf_heel: jax.Array, grf_toe: jax.Array, pelvis_pos: jax.Array,
                      alive: ArrayLike, dt: float, *,
                      skip_s: float = 0.0, threshold: float = 0.02,
                      t_start: float | None = None) -> ThesisCycle:
    """Stride statistics from consecutive right ICs (both at t >= skip_s) -> ThesisCycle.
    ev from :func:`thesis_events`; grf_heel/grf_toe (B, T, 2) [BW], pelvis_pos (B, T, 2) [m],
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
    period, slen = mean_where(per, s_ok), mean_where(length, s_ok)
    # phase of every event type inside every stride: first event in [IC_k, IC_k+1)
    et = ev.time                                                        # (B, 10, K)
    inside = (et[:, :, None, :] >= t0[:, None, :, None]) & (et[:, :, None, :] < t1[:, None, :, None])
    first = jnp.min(jnp.where(inside, et[:, :, None, :], jnp.inf), -1)  # (B, 10, K-1)
    ph = (first - t0[:, None]) / (t1 - t0)[:, None]
    ph_ok = s_ok[:, None] & jnp.isfinite(first)
    event_phase = mean_where(ph, ph_ok)                               # (B, 10)
    f_oic = jnp.where(ph_ok[:, 5], ph[:, 5], jnp.nan)
    asym = mean_where(jnp.abs(1 - 2 * f_oic), ph_ok[:, 5])
    # double support over complete strides
    ts = t_start + dt * jnp.arange(T)
    start = jnp.min(jnp.where(s_ok, t0, jnp.inf), -1)
    end = jnp.max(jnp.where(s_ok, t1, -jnp.inf), -1)
    win = (ts[None] >= start[:, None]) & (ts[None] < end[:, None]) & alive
    both = jnp.all((grf_heel + grf_toe) > threshold, -1)
    dsup = mean_where(both.astype(jnp.float32), win)
    dist, _ = distance_before_fall(px, alive)
    fell = ~jnp.all(alive, -1)
    fall_t = jnp.where(fell, t_start + dt * jnp.argmax(~alive, -1), jnp.inf)
    return ThesisCycle(period, slen, slen / period, 120.0 / period, dsup, asym,
                      jnp.sum(s_ok, -1), event_phase, dist, fall_t)


@partial(jax.jit, static_argnames=("dt", "t_start", "skip_s", "threshold", "max_events", "debounce_s",
                                   "thigh", "shank"))
def _analyse(grf_heel: jax.Array, grf_toe: jax.Array, joint_angle: jax.Array, trunk_angle: jax.Array,
             pelvis_pos: jax.Array, alive: jax.Array, *, dt: float, t_start: float, skip_s: float,
             threshold: float, max_events: int, debounce_s: float, thigh: float,
             shank: float) -> tuple[ThesisEvents, ThesisCycle]:
    ev = thesis_events(grf_heel, grf_toe, joint_angle, trunk_angle, alive, dt, thigh=thigh, shank=shank,
                       threshold=threshold, max_events=max_events, t_start=t_start, debounce_s=debounce_s)
    return ev, thesis_parameters(ev, grf_heel, grf_toe, pelvis_pos, alive, dt, skip_s=skip_s,
                               threshold=threshold, t_start=t_start)


def analyse_thesis_cycle(traj: Trajectory, *, thigh: float, shank: float, skip_s: float = 0.0,
                         threshold: float = 0.02, max_events: int = 32, dt: float | None = None,
                         t_start: float | None = None,
                         debounce_s: float = 0.0) -> tuple[ThesisEvents, ThesisCycle]:
    """Thesis events and cycle parameters of a batched ``Trajectory`` -> (ThesisEvents,
    ThesisCycle); ``thigh``, ``shank`` [m] of the model. Jitted (static dt, t_start, skip_s,
    threshold, max_events, segment lengths); pass ``dt`` and ``t_start`` explicitly when
    calling it inside your own jit."""
    dt, t0 = _time_grid(traj, dt, t_start)
    return _analyse(traj.grf_heel, traj.grf_toe, traj.joint_angle, traj.trunk_angle,
                    traj.pelvis_pos, traj.alive, dt=dt, t_start=t0, skip_s=float(skip_s),
                    threshold=float(threshold), max_events=int(max_events),
                    debounce_s=float(debounce_s), thigh=float(thigh), shank=float(shank))
