"""The supportive harness (thesis §3.1.0.2 Eq. 3.2, §3.3.2.1): an elastic from a rail to an
attachment point on the trunk, whose wrench goes on the pelvis body. Its settings are the
config's ``[harness]`` section, :class:`mjxgait.core.schema.HarnessConfig` (stiffness
[N/m], lengths [m], damping [N s/m], ``follow``, ``attach_height``, ``window_s``). Pure JAX
functions of one ``mjx.Data`` (vmap for a batch)."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from mjxgait.body.model import GaitModel
from mjxgait.core._mjx import mjx
from mjxgait.core.schema import HarnessConfig

DEFAULT_HARNESS_DAMPING = 400.0


def harness_force(gm: GaitModel, cfg: HarnessConfig, data: mjx.Data) -> jax.Array:
    """(3,) world force on the attachment point [N]: tension only when stretched (Eq. 3.2
    without the sign convention), k (d - L0) + c d', clipped at >= 0, along
    attachment -> anchor. The anchor slides with the body, so only the pelvis' vertical
    velocity enters d' (no horizontal drag). Eq. 3.2's "-F_p/2" (half the previous
    frame's force, GAIT2DE's dissipation) is replaced by this viscous term (stateless)."""
    pq, pv = gm.pelvis_qpos, gm.pelvis_qvel
    tilt, h = data.qpos[pq[2]], cfg.attach_height
    # attachment point: trunk axis in world = (-sin t, 0, cos t) for hinge axis (0,-1,0)
    px = data.qpos[pq[0]] - h * jnp.sin(tilt)
    pz = data.qpos[pq[1]] + h * jnp.cos(tilt)
    vz = data.qvel[pv[1]] - h * jnp.sin(tilt) * data.qvel[pv[2]]
    H = cfg.anchor_height if cfg.anchor_height > 0 else gm.harness_anchor_height + h
    c = cfg.damping if cfg.damping > 0 else DEFAULT_HARNESS_DAMPING
    if cfg.follow == "feet":
        ax = jnp.mean(data.geom_xpos[gm.foot_geoms, 0])
    elif cfg.follow == "com":
        ax = data.subtree_com[gm.pelvis_body, 0]
    else:
        ax = px
    dx, dz = ax - px, H - pz                    # attachment -> anchor
    dist = jnp.sqrt(dx * dx + dz * dz + 1e-12)
    ddot = -dz * vz / dist                      # d/dt |A - P| with A moving horizontally
    tension = jnp.where(dist > cfg.rest_length,
                        jnp.maximum(cfg.k * (dist - cfg.rest_length) + c * ddot, 0.0), 0.0)
    return jnp.stack([tension * dx / dist, jnp.zeros_like(dx), tension * dz / dist])


def harness_wrench(gm: GaitModel, cfg: HarnessConfig, data) -> jax.Array:
    """(6,) [force, torque] in world axes for ``xfrc_applied[pelvis]``: the harness force
    acts on the attachment point, so the wrench at the pelvis COM adds (point - COM) x F.
    ``data`` needs ``qpos``, ``qvel``, ``subtree_com``/``geom_xpos`` (MuJoCo C data works too)."""
    f = harness_force(gm, cfg, data)
    tilt = data.qpos[gm.pelvis_qpos[2]]
    a = float(gm.pelvis_ipos[0])                # pelvis COM x offset in its frame
    # hinge axis (0,-1,0): body x axis in world = (cos t, 0, sin t)
    h = cfg.attach_height
    r = jnp.stack([-a * jnp.cos(tilt) - h * jnp.sin(tilt), jnp.zeros_like(tilt),
                   -a * jnp.sin(tilt) + h * jnp.cos(tilt)])     # attachment point - COM
    return jnp.concatenate([f, jnp.cross(r, f)])


def apply_harness(gm: GaitModel, cfg: HarnessConfig, data: mjx.Data) -> mjx.Data:
    """Write the harness wrench into ``data.xfrc_applied[pelvis]``; no-op if disabled."""
    if not cfg.enabled:
        return data
    w = harness_wrench(gm, cfg, data).astype(data.xfrc_applied.dtype)
    if cfg.window_s:
        t0, t1 = cfg.window_s
        w = jnp.where((data.time >= t0) & (data.time < t1), w, jnp.zeros_like(w))
    return data.replace(xfrc_applied=data.xfrc_applied.at[gm.pelvis_body].set(w))
