"""Shared pytrees and fixed naming conventions of mjxgait.

Every module agrees on these orders; they are data, never re-derived ad hoc.

Conventions (gait2d, thesis ch. 3, SCONE H0918):
- muscles: 9 per leg, right leg first, ``MUSCLE_NAMES[i] = f"{m}_{side}"``.
- joints: ``JOINT_NAMES``; angles in rad with OpenSim signs: hip flexion > 0,
  knee flexion < 0 (range -120..-5 deg), ankle dorsiflexion > 0.
- sagittal plane: x forward, z up (MuJoCo world frame).
- trunk angle: forward lean > 0 (rad), 0 = upright (torso is welded to the pelvis in
  H0918, so trunk angle = -pelvis tilt).
"""
from __future__ import annotations

from typing import NamedTuple

import jax

MUSCLES_PER_LEG: tuple[str, ...] = (
    "hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem",
    "vasti", "gastroc", "soleus", "tib_ant",
)
SIDES: tuple[str, ...] = ("r", "l")
MUSCLE_NAMES: tuple[str, ...] = tuple(f"{m}_{s}" for s in SIDES for m in MUSCLES_PER_LEG)
JOINTS_PER_LEG: tuple[str, ...] = ("hip", "knee", "ankle")
JOINT_NAMES: tuple[str, ...] = tuple(f"{j}_{s}" for s in SIDES for j in JOINTS_PER_LEG)
N_MUSCLES = len(MUSCLE_NAMES)   # 18
N_JOINTS = len(JOINT_NAMES)     # 6


class Sensors(NamedTuple):
    """What the body tells the spinal network at one control tick (one candidate).

    Shapes are for one candidate; a batch adds a leading axis.

    Attributes:
      muscle_length:   (18,) normalised fibre length (l_mtu - l_slack) / l_opt  [l_opt]  (II)
      muscle_velocity: (18,) lengthening velocity d/dt of the above, > 0 = lengthening [l_opt/s] (Ia = max(0, .))
      muscle_force:    (18,) tension / F_max, >= 0 [1]  (Ib)
      grf_heel:        (2,)  vertical heel ground reaction force [right, left] / body weight (GB)
      grf_toe:         (2,)  vertical toe ground reaction force [right, left] / body weight (GF)
      trunk_angle:     ()    trunk forward lean [rad] (FF/FB with K_dt = 0.03, thesis §3.4.2)
      trunk_angvel:    ()    d/dt trunk_angle [rad/s]
      joint_angle:     (6,)  JOINT_NAMES order [rad]
      joint_vel:       (6,)  [rad/s]
      pelvis_pos:      (2,)  pelvis origin [x forward, z up] [m]
      pelvis_vel:      (2,)  [m/s]
    """

    muscle_length: jax.Array
    muscle_velocity: jax.Array
    muscle_force: jax.Array
    grf_heel: jax.Array
    grf_toe: jax.Array
    trunk_angle: jax.Array
    trunk_angvel: jax.Array
    joint_angle: jax.Array
    joint_vel: jax.Array
    pelvis_pos: jax.Array
    pelvis_vel: jax.Array


class Trajectory(NamedTuple):
    """Decimated record of one rollout (default 100 Hz). Leading axis T = samples; a batch
    adds a leading axis before it. Sampled every ``record_dt`` seconds, first sample at
    ``t = record_dt``.

    Attributes:
      t:               (T,)    time [s]
      joint_angle:     (T, 6)  [rad], JOINT_NAMES order, OpenSim signs
      excitation:      (T, 18) muscle excitation u in [0, 1]
      activation:      (T, 18) muscle activation a in [0, 1]
      grf_heel:        (T, 2)  vertical heel force [right, left] / body weight
      grf_toe:         (T, 2)  vertical toe force [right, left] / body weight
      pelvis_pos:      (T, 2)  [x, z] [m]
      pelvis_vel:      (T, 2)  [vx, vz] [m/s]
      trunk_angle:     (T,)    forward lean [rad]
      muscle_force:    (T, 18) tension / F_max
      muscle_power:    (T, 18) mechanical power of each muscle, F * shortening speed [W]
                                (> 0 while the muscle does positive work)
      alive:           (T,)    bool: not fallen and state finite at this sample
      metabolic_energy: (T,)   gross metabolic energy since t = 0 [J] (Bhargava 2004 +
                                basal, :mod:`mjxgait.body.metabolics`); None if not recorded
    """

    t: jax.Array
    joint_angle: jax.Array
    excitation: jax.Array
    activation: jax.Array
    grf_heel: jax.Array
    grf_toe: jax.Array
    pelvis_pos: jax.Array
    pelvis_vel: jax.Array
    trunk_angle: jax.Array
    muscle_force: jax.Array
    muscle_power: jax.Array
    alive: jax.Array
    metabolic_energy: jax.Array = None
