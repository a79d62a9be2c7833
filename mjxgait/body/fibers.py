"""Muscle fibre state for the energy models and the compliant muscles (thesis §4.3.2;
:mod:`mjxgait.body.muscle`): the compliant MTUs' length and velocity at the state
``mjx.step`` integrates from, MuJoCo's rigid-muscle passive force, and the
:class:`~mjxgait.body.muscle.MuscleOut` of all 18 muscles. Pure JAX functions of one
``mjx.Data``."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxgait.body import muscle as msl
from mjxgait.body.model import GaitModel, actuator_velocity
from mjxgait.core._mjx import mjx


def compliant_mtu(gm: GaitModel, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
    """(k,) MTU length [m] and lengthening velocity [m/s] of the compliant muscles at the
    state ``mjx.step`` will integrate from: after a step, ``ten_length`` belongs to the
    previous positions, so the length is advanced by ``dt * ten_J @ qvel`` (first order)."""
    t = gm.compliant_tendon_ids
    v = data._impl.ten_J[t] @ data.qvel
    return data.ten_length[t] + gm.timestep * v, v


def rigid_passive(gm: GaitModel, lmn):
    """MuJoCo's muscle passive force (``mju_muscleBias``) [N] at normalised length ``lmn``:
    half-quadratic from 1 to b = (1 + lmax)/2, linear beyond, fpmax * F at b."""
    prm = gm.mj_model.actuator_gainprm[gm.muscle_actuator_ids]
    force, lmax, fpmax = prm[:, 2], prm[:, 5], prm[:, 7]
    b = 0.5 * (1.0 + lmax)
    x = (lmn - 1.0) / (b - 1.0)
    quad = 0.5 * jnp.clip(x, 0.0, 1.0) ** 2
    return force * fpmax * jnp.where(lmn <= b, quad, 0.5 + (lmn - b) / (b - 1.0))


def fiber_state(gm: GaitModel, data: mjx.Data, fiber: msl.MuscleOut | None = None) -> msl.MuscleOut:
    """:class:`~mjxgait.body.muscle.MuscleOut` of all 18 muscles (MUSCLE_NAMES order), the
    input of the energy models: rigid muscles from MuJoCo (fibre = MTU minus slack tendon,
    passive part from MuJoCo's curve, active = tension - passive, ``fl`` not computed:
    NaN), compliant ones from their own state ``fiber``."""
    a = gm.muscle_actuator_ids
    lmn = (data.actuator_length[a] - gm.lslack) / gm.lopt
    tension = jnp.maximum(-data.actuator_force[gm.muscle_force_ids], 0.0)
    passive = rigid_passive(gm, lmn)
    out = msl.MuscleOut(tendon_force=tension, fiber_length=lmn, fiber_velocity=actuator_velocity(data)[a],
                        active_force=jnp.maximum(tension - passive, 0.0), passive_force=passive,
                        fl=jnp.full_like(lmn, jnp.nan))
    if fiber is not None and len(gm.compliant):
        out = msl.MuscleOut(*(x.at[gm.compliant].set(y) for x, y in zip(out, fiber)))
    return out
