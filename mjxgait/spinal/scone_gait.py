"""SCONE's gait-state reflex controller (``controller.arch = "scone_gait"``): the
``GaitStateController`` with per-state ``ReflexController`` children, exactly as SCONE's
regression case ``f0914m.GH2010v7.S10CW.D10`` configures it (its ``config.scone``,
signature "GH2010v7", Geyer & Herr 2010 in SCONE's reflex vocabulary). Both legs share
every parameter. Muscles are found by name through a map, so any muscle set that has the
seven SCONE targets works (H0914: 7 per leg; gait2d/H0918: 9 per leg).

Sources [S], [spot], [C]: :mod:`mjxgait.spinal.scone_table`.

Reflexes. Each active reflex adds its output u to its target's excitation. Reflex.cpp:40-45
clamps u to [min_control_value, max_control_value], which are +-inf by default. The
excitation is the sum of the inputs (Model.cpp:246-261 clears them, then the controllers
add). A sensor is read at t - delay (model/SensorDelayAdapter.cpp:38); before t = 0 the
first frame is used (core/Storage.h:184-188).
  MuscleReflex (controllers/MuscleReflex.h:85-88, MuscleReflex.cpp:30-51 and 84-97):
    u = C0 + KL (L - L0) + [KV (V - V0)]+ + KF (F - F0),   L, V, F at t - delay
    L = fibre length / l_opt (Sensors.h:45), V = fibre lengthening velocity [l_opt/s]
    (Sensors.h:53), F = force / F_max (Sensors.h:37). allow_neg_L = 1, allow_neg_V = 0 and
    allow_neg_F = 1 (MuscleReflex.cpp:35, 39, 43): only the velocity term is rectified.
    Defaults: K* = 0, L0 = 1, V0 = F0 = C0 = 0. Source = the target unless ``source`` is
    given (same leg; a "_o" suffix means the other leg, model/Location.cpp).
  ConditionalMuscleReflex (ConditionalMuscleReflex.cpp:38-60; core/Range.h:30-34): when
    the dof q(t - d) lies outside [pos_min, pos_max] and signbit(violation) ==
    signbit(dq(t - d)), the output is u = C0 alone; otherwise it is the MuscleReflex u.
    violation = q - pos_max above the range and q - pos_min below it. std::signbit(0) is
    false, so dq = 0 counts as positive.
  DofReflex (DofReflex.cpp:57-78):
    u = C0 + KP (P0 - q(t - d)) + KV (V0 - dq(t - d))
    (condition = 0, allow_neg_* = 1, filter_cutoff_frequency = 0 in [C]: no filter)

Where this body differs from SCONE's, these are the choices:
  - leg load and the sagittal foot position: :mod:`mjxgait.spinal.scone_states`; the joint
    offsets are the model's (:class:`mjxgait.body.model.BodyFacts`, passed by the builder).
  - pelvis_tilt = -trunk_angle and its rate = -trunk_angvel (the torso is welded; the
    Human0914 "back" joint is a WeldJoint). hip_flexion, knee_angle and ankle_angle are
    joint_angle / joint_vel.
  - L, V, F are Sensors.muscle_length / muscle_velocity / muscle_force (fibre length and
    velocity over l_opt, force / F_max), SCONE's normalisations.
  - A delay is round(delay / dt) control ticks of a per-tick sensor ring buffer. SCONE
    interpolates between integration steps, so the two agree at multiples of dt. This
    delays the *sensors*, as SCONE does. :mod:`mjxgait.spinal.reflex_gait` delays outputs,
    which differs when the gait state switches within a delay.
  - The summed excitation is clipped to [0, 1] (the Controller contract; Human0914 has
    min_control 0 and max_control 1). Muscles that no reflex targets get 0.
  - The state is Unknown at t = 0 and is resolved on the first tick, as SCONE's first update
    resolves it.

Reused from :mod:`mjxgait.spinal.reflex`: :func:`~mjxgait.spinal.reflex.delay_buffer`.
The gait-state machine: :mod:`mjxgait.spinal.scone_states`; the case's reflex table and
parameter names: :mod:`mjxgait.spinal.scone_table`.
Not reused: reflex_gait's GH2010. That version has a smooth stance, output delays, the
theta_TO swing lean, rectified length terms and the k_phi knee reflex. SCONE's version
wins, as described above.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.core.errors import ConfigError
from mjxgait.core.params import ParamSpec
from mjxgait.core.types import JOINTS_PER_LEG, MUSCLES_PER_LEG, Sensors
from mjxgait.spinal.controller import ControllerBase
from mjxgait.spinal.reflex import delay_buffer
from mjxgait.spinal.scone_states import LIFTOFF, STATES, UNKNOWN, leg_load, sagittal_positions, update_leg_states
from mjxgait.spinal.scone_table import (COND_DEFAULTS, DOF_DEFAULTS, GH2010V7, MUSCLE_DEFAULTS, SCONE_MUSCLES,
                                        Reflex, scone_gait_spec, spec_name)

#: SCONE dof names (sided ones without the side) -> index in our joint order per leg.
DOF_JOINT: dict[str, int] = {"hip_flexion": JOINTS_PER_LEG.index("hip"),
                             "knee_angle": JOINTS_PER_LEG.index("knee"),
                             "ankle_angle": JOINTS_PER_LEG.index("ankle")}


# -- sensor channels ------------------------------------------------------------------------------
class _Layout(NamedTuple):
    """Channel indices in the per-tick sensor vector: L, V, F (2 nm each, R then L), then
    dof positions [pelvis_tilt, hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l] and the
    same velocities."""

    nm: int

    @property
    def size(self) -> int:
        return 6 * self.nm + 14

    def muscle(self, quantity: str, m: int, opposite: bool = False) -> np.ndarray:
        q = "LVF".index(quantity)
        legs = np.array([1, 0] if opposite else [0, 1])
        return q * 2 * self.nm + legs * self.nm + m

    def dof(self, name: str, vel: bool, opposite: bool = False) -> np.ndarray:
        base = 6 * self.nm + (7 if vel else 0)
        if name == "pelvis_tilt":
            return np.array([base, base])
        legs = np.array([1, 0] if opposite else [0, 1])
        return base + 1 + legs * len(JOINTS_PER_LEG) + DOF_JOINT[name]


def sensor_vector(sensors: Sensors) -> jax.Array:
    """The per-tick channels of :class:`_Layout` from :class:`Sensors`."""
    return jnp.concatenate([
        sensors.muscle_length, sensors.muscle_velocity, sensors.muscle_force,
        -jnp.reshape(sensors.trunk_angle, (1,)), sensors.joint_angle,
        -jnp.reshape(sensors.trunk_angvel, (1,)), sensors.joint_vel]).astype(jnp.float32)


def _side(name: str) -> tuple[str, bool]:
    return (name[:-2], True) if name.endswith("_o") else (name, False)


# -- controller -------------------------------------------------------------------------------------
class SconeGaitState(NamedTuple):
    """buffer: (D, C) past sensor vectors, newest first (D = longest delay in ticks + 1);
    leg_state: (2,) int32 [right, left], -1 = Unknown; primed: () bool, buffer filled."""

    buffer: jax.Array
    leg_state: jax.Array
    primed: jax.Array


@dataclass(frozen=True)
class SconeGaitController(ControllerBase):
    """SCONE GaitStateController + ReflexControllers (module doc);
    ``step(p, state, sensors, t) -> (state, u (2 nm,), aux)``.

    reflexes: the SCONE reflex table (default :data:`GH2010V7`); spec: default
    :func:`scone_gait_spec` (any order, read by name); dt: control tick [s]; delays: apply
    the reflex delays (False: all 0, a diagnostic); muscles: our muscle names per leg in
    sensor/output order (default MUSCLES_PER_LEG); muscle_map: (SCONE name, our name) pairs
    (default: same names); knee_in_femur, ankle_in_tibia, hip_from_com (keyword-only,
    required): the model's joint offsets (forward, up) [m] in the femur, tibia and pelvis
    frames (the last from the pelvis COM, :class:`mjxgait.body.model.BodyFacts`), see
    :func:`~mjxgait.spinal.scone_states.sagittal_positions`; leg_length [m] (SCONE Leg::MeasureLength, the
    femur -> tibia -> talus origin distances; None = |knee_in_femur| + |ankle_in_tibia|).
    """

    reflexes: tuple[Reflex, ...] = GH2010V7
    spec: ParamSpec | None = None
    dt: float = 0.005
    delays: bool = True
    muscles: tuple[str, ...] = MUSCLES_PER_LEG
    muscle_map: tuple[tuple[str, str], ...] = ()
    knee_in_femur: tuple[float, float] = field(kw_only=True)
    ankle_in_tibia: tuple[float, float] = field(kw_only=True)
    hip_from_com: tuple[float, float] = field(kw_only=True)
    leg_length: float | None = None

    def __post_init__(self):
        ref = scone_gait_spec(self.reflexes)
        if self.spec is None:
            object.__setattr__(self, "spec", ref)
        if sorted(self.spec.names) != sorted(ref.names):
            raise ValueError("SconeGaitController.spec must have the names of scone_gait_spec(reflexes)")
        missing = sorted({m for r in self.reflexes for m in self._muscles_of(r)} - set(self.muscles))
        if missing:
            raise ValueError(f"scone_gait: no muscle for SCONE muscle(s) {missing} among "
                             f"{list(self.muscles)} (muscle_map: {dict(self.muscle_map)})")

    # -- static structure ---------------------------------------------------------------------
    def _ours(self, scone_muscle: str) -> str:
        return dict(self.muscle_map).get(scone_muscle, scone_muscle)

    def _muscles_of(self, r: Reflex) -> list[str]:
        out = [self._ours(r.target)]
        if r.kind != "DofReflex":
            out.append(self._ours(_side(r.source or r.target)[0]))
        return out

    def ticks(self, delay: float) -> int:
        return int(round(delay / self.dt)) if self.delays else 0

    @property
    def depth(self) -> int:
        return max([self.ticks(r.delay) for r in self.reflexes] + [0]) + 1

    @property
    def layout(self) -> _Layout:
        return _Layout(len(self.muscles))

    @property
    def n_out(self) -> int:
        return 2 * len(self.muscles)

    # -- protocol -------------------------------------------------------------------------------
    def init(self, p) -> SconeGaitState:
        """Empty buffer (filled with the first tick's sensors, SCONE's oldest frame), both
        legs Unknown."""
        del p
        return SconeGaitState(delay_buffer(jnp.zeros(self.layout.size), (self.depth - 1,)),
                              jnp.full((2,), UNKNOWN, jnp.int32), jnp.bool_(False))

    def _value(self, q, r: Reflex, key: str, defaults: dict):
        n = spec_name(r.key_name(key))
        return q[n] if n in q else jnp.float32(defaults[key])

    def reflex_outputs(self, q, r: Reflex, buf):
        """(2,) output of reflex ``r`` for [right, left] from the sensor buffer (its delay)."""
        lay, k = self.layout, self.ticks(r.delay)
        given = dict(r.par)
        read = lambda ch: buf[k, ch]                             # noqa: E731
        if r.kind == "DofReflex":
            src, opp = _side(r.source)
            v = lambda key: self._value(q, r, key, DOF_DEFAULTS)  # noqa: E731
            pos, vel = read(lay.dof(src, False, opp)), read(lay.dof(src, True, opp))
            u = v("C0") + v("KP") * (v("P0") - pos) + v("KV") * (v("V0") - vel)
            return jnp.broadcast_to(u, (2,))
        src, opp = _side(r.source or r.target)
        m = self.muscles.index(self._ours(src))
        v = lambda key: self._value(q, r, key, MUSCLE_DEFAULTS)   # noqa: E731
        reflex = jnp.zeros(2, jnp.float32)
        if "KL" in given:
            reflex = reflex + v("KL") * (read(lay.muscle("L", m, opp)) - v("L0"))          # allow_neg_L
        if "KV" in given:
            reflex = reflex + jnp.maximum(v("KV") * (read(lay.muscle("V", m, opp)) - v("V0")), 0.0)
        if "KF" in given:
            reflex = reflex + v("KF") * (read(lay.muscle("F", m, opp)) - v("F0"))          # allow_neg_F
        if r.kind == "ConditionalMuscleReflex":
            c = lambda key: self._value(q, r, key, COND_DEFAULTS)  # noqa: E731
            qd, dqd = read(lay.dof(r.dof, False)), read(lay.dof(r.dof, True))
            lo, hi = c("pos_min"), c("pos_max")
            violation = jnp.where(qd < lo, qd - lo, jnp.where(qd > hi, qd - hi, 0.0))
            outside = (qd < lo) | (qd > hi)
            suppress = outside & (jnp.signbit(violation) == jnp.signbit(dqd))
            reflex = jnp.where(suppress, 0.0, reflex)
        return v("C0") + reflex

    def step(self, p, state: SconeGaitState, sensors: Sensors, t):
        q = self.spec.view(jnp.asarray(p, jnp.float32))
        g = lambda n: q[spec_name(n)]                             # noqa: E731
        now = sensor_vector(sensors)
        shifted = jnp.concatenate([now[None], state.buffer[:-1]], axis=0)
        buf = jnp.where(state.primed, shifted, jnp.broadcast_to(now, state.buffer.shape))
        load = leg_load(sensors)
        sag = sagittal_positions(sensors, self.knee_in_femur, self.ankle_in_tibia, self.hip_from_com)
        ll = (math.hypot(*self.knee_in_femur) + math.hypot(*self.ankle_in_tibia)
              if self.leg_length is None else self.leg_length)
        thr = g("stance_load_threshold")
        legs = update_leg_states(state.leg_state, load, sag, thr, thr, ll, g("late_stance_threshold"),
                                 g("liftoff_threshold"), g("landing_threshold"))
        nm = len(self.muscles)
        u = jnp.zeros((2, nm), jnp.float32)
        for r in self.reflexes:
            mask = jnp.asarray([s in r.states.split() for s in STATES])
            active = mask[legs].astype(jnp.float32)                # legs is never Unknown here
            tgt = self.muscles.index(self._ours(r.target))
            u = u.at[:, tgt].add(active * self.reflex_outputs(q, r, buf))
        u = jnp.clip(u.reshape(2 * nm), 0.0, 1.0)
        stance = (legs <= LIFTOFF).astype(jnp.float32)
        aux = {"gait_state": legs.astype(jnp.float32), "stance": stance, "leg_load": load,
               "sagittal_pos": sag}
        return SconeGaitState(buf, legs, jnp.bool_(True)), u, aux


# -- factory ---------------------------------------------------------------------------------------
def make_from_options(opts: dict, dt: float, body) -> SconeGaitController:
    """Controller from ``controller.options``: ``delays`` (bool, default true), ``muscles``
    (our muscle names per leg in the body's order, default MUSCLES_PER_LEG), ``muscle_map``
    ({SCONE name: our name}, default the same names). Joint offsets from ``body`` (the
    model's :class:`mjxgait.body.model.BodyFacts`). Bad options -> ConfigError."""
    opts = dict(opts)
    delays = opts.pop("delays", True)
    muscles = opts.pop("muscles", list(MUSCLES_PER_LEG))
    mmap = opts.pop("muscle_map", {})
    if opts:
        raise ConfigError(f"controller.options: scone_gait takes only 'delays', 'muscles' and "
                          f"'muscle_map', got {sorted(opts)}")
    if not isinstance(delays, bool):
        raise ConfigError(f"controller.options.delays must be true/false, got {delays!r}")
    if not (isinstance(muscles, (list, tuple)) and muscles and all(isinstance(m, str) for m in muscles)):
        raise ConfigError(f"controller.options.muscles must be a list of muscle names, got {muscles!r}")
    if not (isinstance(mmap, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in mmap.items())):
        raise ConfigError(f"controller.options.muscle_map must be a table of name = name, got {mmap!r}")
    unknown = sorted(set(mmap) - set(SCONE_MUSCLES))
    if unknown:
        raise ConfigError(f"controller.options.muscle_map: unknown SCONE muscle(s) {unknown}; "
                          f"known: {list(SCONE_MUSCLES)}")
    try:
        return SconeGaitController(dt=dt, delays=delays, muscles=tuple(muscles),
                                   muscle_map=tuple(sorted(mmap.items())), knee_in_femur=body.knee_in_femur,
                                   ankle_in_tibia=body.ankle_in_tibia, hip_from_com=body.hip_from_com)
    except ValueError as e:
        raise ConfigError(f"controller.options: {e}") from None


def from_config(opts: dict, ctx) -> SconeGaitController:
    """Registry factory (``controller.arch = "scone_gait"``), see :func:`make_from_options`."""
    return make_from_options(opts, ctx.dt, ctx.needs_body("scone_gait"))


__all__ = ["SconeGaitController", "SconeGaitState", "sensor_vector", "from_config", "make_from_options"]
