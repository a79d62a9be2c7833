"""The gait-state machine of SCONE's ``GaitStateController`` for
:mod:`mjxgait.spinal.scone_gait`: leg load, the sagittal foot position and one state update.

Gait state of leg i, with c = the other leg (controllers/GaitStateController.cpp;
[S], [C] as in :mod:`mjxgait.spinal.scone_table`):
  load_i = |F_contact,i| / BW            (model/Leg.cpp:71 GetLoad, model/Sensors.h:115)
  ST_i = load_i > stance_load_threshold  (GaitStateController.cpp:139; leg_load_sensor_delay
                                          = 0 in [C], so no delay)
  SW_i = load_i <= swing_load_threshold  (:140; swing_load_threshold defaults to
                                          stance_load_threshold, :48)
  x_i = x(foot body COM) - x(pelvis COM) (:141; foot = femur.child(0).child(0) = talus,
                                          sconeopensim3/ModelOpenSim3.cpp:302-310; base =
                                          the femur's parent, model/Leg.h:27)
  LS_i = x_i < l * late_stance_threshold;  LO_i = x_i < l * liftoff_threshold;
  LD_i = x_i > l * landing_threshold       (:143-145; defaults 0, -1, 0 at :49-51;
                                          l = leg length, model/Leg.cpp:59 MeasureLength)
  B_i = ST_c and x_i < x_c               ("the other leg is loaded and ahead")
  Unknown     -> ST_i ? (B_i ? Liftoff : LS_i ? LateStance : EarlyStance)
                      : (LD_i ? Landing : Swing)                          (:157-173)
  EarlyStance -> Liftoff if B_i, else LateStance if LS_i                  (:175-182)
  LateStance  -> Liftoff if B_i or LO_i                                   (:184-191)
  Liftoff     -> Swing if SW_i                                            (:193-197)
  Swing       -> EarlyStance if ST_i and x_i > x_c; Landing if not ST_i and LD_i (:199-206)
  Landing     -> EarlyStance if ST_i                                      (:208-212)
Each ConditionalController is active while its leg's state is in its ``states``
(:226-241). There is one per leg, under the same parameter prefix
"S" + bitset<5>.to_string() + "." (:74-97). Bit k is state k and the string starts at
Landing, so S00011 = EarlyStance + LateStance. This sharing is what makes the legs
symmetric.

Choices for this body: load_i = (heel + toe vertical force) / BW
(:class:`~mjxgait.core.types.Sensors`), not the norm of the 3-D contact force (horizontal
friction is left out); x_i from planar kinematics (:func:`sagittal_positions`) with the
offsets of the loaded model, the foot COM at the ankle (H0914 talus mass_center 0 0 0), no
knee translation that changes with the angle.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxgait.core.types import Sensors

STATES: tuple[str, ...] = ("EarlyStance", "LateStance", "Liftoff", "Swing", "Landing")
UNKNOWN, EARLY, LATE, LIFTOFF, SWING, LANDING = -1, 0, 1, 2, 3, 4


def sagittal_positions(sensors: Sensors, knee_in_femur: tuple[float, float],
                       ankle_in_tibia: tuple[float, float], hip_from_com: tuple[float, float]) -> jax.Array:
    """(2,) [right, left] x(ankle) - x(pelvis COM) [m] (SCONE's ``sagittal_pos``, foot body =
    talus, COM at the ankle): the planar chain pelvis COM -> hip -> knee -> ankle, each
    offset (forward, up) in its segment's frame rotated by the segment's absolute angle
    a (counter-clockwise, x forward, z up; x-part dx cos a - dz sin a): pelvis -lean,
    thigh a_t = hip - lean, shank a_t + knee (the convention of :mod:`mjxgait.spinal.leg`).
    The offsets are the model's (:class:`mjxgait.body.model.BodyFacts`)."""
    lean = sensors.trunk_angle
    ja = sensors.joint_angle
    hip, knee = ja[jnp.array([0, 3])], ja[jnp.array([1, 4])]
    rx = lambda off, a: off[0] * jnp.cos(a) - off[1] * jnp.sin(a)   # noqa: E731
    a_t = hip - lean
    return rx(hip_from_com, -lean) + rx(knee_in_femur, a_t) + rx(ankle_in_tibia, a_t + knee)


def leg_load(sensors: Sensors) -> jax.Array:
    """(2,) leg load [BW]: vertical heel + toe force (SCONE: |contact force| / BW)."""
    return sensors.grf_heel + sensors.grf_toe


def update_leg_states(state, load, sag, stance_thr, swing_thr, leg_length,
                      late_thr=0.0, liftoff_thr=-1.0, landing_thr=0.0):
    """One GaitStateController::UpdateLegStates (GaitStateController.cpp:132-222) for both
    legs: ``state`` (2,) int32 in {-1 Unknown, 0..4 = STATES}, ``load`` (2,) [BW], ``sag``
    (2,) [m]; thresholds as SCONE's (position ones in leg lengths). -> new state (2,)."""
    st = load > stance_thr
    sw = load <= swing_thr
    late = sag < leg_length * late_thr
    lift = sag < leg_length * liftoff_thr
    land = sag > leg_length * landing_thr
    behind = st[::-1] & (sag < sag[::-1])
    i32 = lambda x: jnp.asarray(x, jnp.int32)                 # noqa: E731
    stance_entry = jnp.where(behind, i32(LIFTOFF), jnp.where(late, i32(LATE), i32(EARLY)))
    nxt = {
        UNKNOWN: jnp.where(st, stance_entry, jnp.where(land, i32(LANDING), i32(SWING))),
        EARLY: jnp.where(behind, i32(LIFTOFF), jnp.where(late, i32(LATE), i32(EARLY))),
        LATE: jnp.where(behind | lift, i32(LIFTOFF), i32(LATE)),
        LIFTOFF: jnp.where(sw, i32(SWING), i32(LIFTOFF)),
        SWING: jnp.where(st & (sag > sag[::-1]), i32(EARLY),
                         jnp.where(~st & land, i32(LANDING), i32(SWING))),
        LANDING: jnp.where(st, i32(EARLY), i32(LANDING)),
    }
    out = jnp.asarray(state, jnp.int32)
    new = out
    for s, v in nxt.items():
        new = jnp.where(out == s, v, new)
    return new
