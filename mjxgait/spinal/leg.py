"""Leg geometry and muscle grouping shared by the reflex walking controllers
(:mod:`mjxgait.spinal.reflex_gait`, :mod:`mjxgait.spinal.reflex_sg2015`).

Leg angle alpha (GH/SG convention): the angle of the hip->ankle axis to the forward
horizontal, pi/2 = vertical, < pi/2 = foot in front; "behind" = larger alpha.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxgait.core.types import MUSCLES_PER_LEG, N_MUSCLES, Sensors
from mjxgait.spinal.reflex import GROUP_INDEX


def leg_angle(hip, knee, trunk, thigh: float, shank: float):
    """World leg angle alpha [rad] of the hip->ankle axis to the forward horizontal; thigh
    and shank [m]: the model's segment lengths (:class:`mjxgait.body.model.BodyFacts`).

    Thigh forward angle from the downward vertical = hip - trunk (trunk lean forward > 0 tilts
    the pelvis and so the thigh backward); shank = thigh + knee (knee < 0 flexed).
    """
    a_t = hip - trunk
    a_s = a_t + knee
    x = thigh * jnp.sin(a_t) + shank * jnp.sin(a_s)          # ankle ahead of the hip
    z = thigh * jnp.cos(a_t) + shank * jnp.cos(a_s)          # ankle below the hip
    return jnp.arctan2(z, x)


def leg_angles(sensors: Sensors, thigh: float, shank: float):
    """(alpha (2,), dalpha/dt (2,)) in the world frame, from joint and trunk angles/rates."""
    ja, jv = sensors.joint_angle, sensors.joint_vel
    prim = (ja[jnp.array([0, 3])], ja[jnp.array([1, 4])], jnp.broadcast_to(sensors.trunk_angle, (2,)))
    tang = (jv[jnp.array([0, 3])], jv[jnp.array([1, 4])], jnp.broadcast_to(sensors.trunk_angvel, (2,)))
    return jax.jvp(lambda h, k, t: leg_angle(h, k, t, thigh, shank), prim, tang)


def behind(alpha):
    """(2,) 1 for the leg further behind (larger alpha; the right leg wins a tie)."""
    r = (alpha[0] >= alpha[1]).astype(jnp.float32)
    return jnp.stack([r, 1.0 - r])


def by_group(S: dict, q: dict, lo: float = 0.0):
    """Excitation (18,) R then L from per-group stimulations ``S[group]`` (2,) plus the
    pre-stimulation ``q["prestim.<group>"]``, clipped into [lo, 1]."""
    cols = [None] * len(MUSCLES_PER_LEG)
    for g, i in GROUP_INDEX.items():
        cols[i] = jnp.broadcast_to(q[f"prestim.{g}"] + S.get(g, 0.0), (2,))
    return jnp.clip(jnp.stack(cols, axis=-1).reshape(N_MUSCLES), lo, 1.0)   # (18,) R then L
