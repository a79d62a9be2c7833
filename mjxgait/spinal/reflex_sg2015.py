"""Song & Geyer 2015 (J Physiol 593:3493) spinal reflex modules on the 9 muscles per leg, in
the 2-D form of Song's own Python implementation (osim-rl ``envs/control/
loco_reflex_song2019.py``, LocoCtrl with ``control_dimension=2``: 37 parameters; M1 without
GLU, M2 without HAM, no M4, M1 with RF). Used by :mod:`mjxgait.spinal.reflex_gait` (variant
"sg2015"); delays are applied there.

Angles follow Song's convention, converted from ours inside :func:`sg_step`:
phi_hip = pi - hip (180 deg straight, smaller = flexed), phi_knee = pi + knee,
phi_ankle = pi/2 - ankle (larger = plantarflexed), alpha = leg angle in the pelvis frame
(world alpha - trunk lean; :func:`~mjxgait.spinal.reflex_gait.leg_angles`), theta = trunk lean.
Supraspinal targets (Song's "brain"): alpha_tgt = c0 - cv * v_x - theta,
hip_tgt = alpha_tgt + knee_tgt / 2; swing initiation in double support goes to the leg with
the larger alpha - alpha_tgt.

Per leg with contact (grf > threshold), load L (own) and L_c (contralateral) [BW] and the
latched phases st (stance), sw (swing), sw0 = st * swing_init, st_st = st - sw0, flex_k,
hold_k, stop_l, hold_l (state machine of LocoCtrl._update_spinal_control_phase):

  HFL = [-PG3 (th-th_t) - DG3 dth]+ st L + [PG6 (a-a_t) + DG6 da]+ (sw0 L_c + sw)
        + [PG10 (phi_hip - hip_t)]+ hold_l                                   (M3, M6, M4')
  GLU = mirror image of HFL;  HAM = HAM_3_GLU * GLU_3 + [-PG9 (a - a_t - a_d)]+ stop_l
  RF  = [FG F_RF]+ (st_st + sw0 (1-L_c)) + [-DG8 dphi_knee]+ hold_k
  VAS = ([FG F_VAS]+ - [PG2 (phi_knee - knee_off)]+) (st_st + sw0 (1-L_c))
        + [-PG10 (phi_knee - knee_t)]+ hold_l
  BFSH = [PG2 (phi_knee - knee_off)]+ (st_st + sw0 (1-L_c))
        + [-DG7 da + PG7 (phi_knee - knee_sw_t)]+ (sw0 L_c + flex_k)
        + [DG8 (dphi_knee - knee_off) PG8 (a - a_t)]+ hold_k + [G9 (HAM_9 - HAM0)]+
        + [PG10 (phi_knee - knee_t)]+ hold_l
  GAS = [FG F_GAS]+ st;  SOL = [FG F_SOL]+ st
  TA  = [PG5 (phi_ankle - ankle_t)]+ - [G_SOL SOL_1]+ st
  u = clip(S0 + ..., 0.01, 1)

Defaults: Song's optimised 2-D parameter file (osim-rl ``osim/control/params_2D.txt``) mapped
through LocoCtrl.set_control_params_RL's scale and offset (value = raw * scale + offset;
bounds from its par_space, widened to contain the default). Note: that code reads
BFSH_8_PG from the BFSH_8_DG entry; the default here reproduces that (-0.1675).
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from mjxgait.spinal.reflex import GROUP_INDEX
from mjxgait.core.types import Sensors
from mjxgait.spinal.leg import by_group, leg_angles

D = math.pi / 180.0
SG_PRESTIM = {g: 0.01 for g in GROUP_INDEX}                 # LocoCtrl pre_stim

# (key, raw value in params_2D.txt, scale, offset, par_space lo, par_space hi, unit)
_RAW: tuple[tuple, ...] = (
    ("theta_tgt", 1.119328508677988943, 10 * D, 0.0, 0.0, 6.0, "rad"),
    ("c0", 0.6386037333655554260, 20 * D, 55 * D, -1.0, 3.0, "rad"),
    ("cv", 0.9728362240600362254, 2 * D, 0.0, 0.0, 5.0, "rad s/m"),
    ("alpha_delta", 1.877037407500071309, 5 * D, 0.0, 0.0, 3.0, "rad"),
    ("knee_sw_tgt", 1.128739266136006281, 20 * D, 120 * D, -2.0, 3.0, "rad (phi_knee)"),
    ("knee_tgt", 0.8879728712476970820, 15 * D, 160 * D, -90 / 15, 20 / 15, "rad (phi_knee)"),
    ("knee_off_st", 0.7255052500075952482, 10 * D, 165 * D, -1.0, 1.5, "rad (phi_knee)"),
    ("ankle_tgt", 1.010198045514414833, 20 * D, 60 * D, 0.0, 3.0, "rad (phi_ankle)"),
    ("HFL_3_PG", 1.570908287469311215, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("HFL_3_DG", 1.327439317723148715, 1.0, 0.0, 0.0, 3.0, "s/rad"),
    ("HFL_6_PG", 1.119314390058665953, 1.0, 0.0, 0.0, 3.0, "1/rad"),
    ("HFL_6_DG", 1.086496090887254518, 0.1, 0.0, 0.0, 3.0, "s/rad"),
    ("HFL_10_PG", 1.113186351486768810, 1.0, 0.0, 0.0, 3.0, "1/rad"),
    ("GLU_3_PG", 0.6353293539744147012, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("GLU_3_DG", 0.7904364918650905736, 0.5, 0.0, 0.0, 3.0, "s/rad"),
    ("GLU_6_PG", 3.210699105609887472, 1.0, 0.0, 0.0, 3.0, "1/rad"),
    ("GLU_6_DG", 1.588350920907625641, 0.1, 0.0, 0.0, 3.0, "s/rad"),
    ("GLU_10_PG", 1.476670083587768634, 0.5, 0.0, 0.0, 3.0, "1/rad"),
    ("HAM_3_GLU", 0.7136918515876745639, 1.0, 0.0, 0.0, 3.0, "1"),
    ("HAM_9_PG", -0.07363835148013120335, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("RF_1_FG", 0.9106591834081183556, 0.3, 0.0, 0.0, 3.0, "1"),
    ("RF_8_DG_knee", 0.3353783123616468353, 0.1, 0.0, 0.0, 3.0, "s/rad"),
    ("VAS_1_FG", 0.8933521147547134333, 1.0, 0.0, 0.0, 3.0, "1"),
    ("VAS_2_PG", 0.4385861200707432683, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("VAS_10_PG", 0.5986912762749099226, 0.3, 0.0, 0.0, 3.0, "1/rad"),
    ("BFSH_2_PG", -0.1035393377017505556, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("BFSH_7_DG_alpha", 2.190583337350785698, 0.2, 0.0, 0.0, 3.0, "s/rad"),
    ("BFSH_7_PG", 0.3045678413229035431, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("BFSH_8_DG", -0.1674545655429220403, 1.0, 0.0, 0.0, 3.0, "s/rad"),
    ("BFSH_8_PG", -0.1674545655429220403, 1.0, 0.0, 0.0, 3.0, "1/rad (= BFSH_8_DG entry)"),
    ("BFSH_9_G_HAM", 1.665285300707207039, 2.0, 0.0, 0.0, 3.0, "1"),
    ("BFSH_9_HAM0", 0.3822475224227394053, 0.3, 0.0, 0.0, 3.0, "1"),
    ("BFSH_10_PG", -0.3636794552253121982, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("GAS_2_FG", 0.9865487385978161106, 1.2, 0.0, 0.0, 3.0, "1"),
    ("SOL_1_FG", 0.5551974997110373788, 1.2, 0.0, 0.0, 3.0, "1"),
    ("TA_5_PG", 0.6606532326251940423, 2.0, 0.0, 0.0, 3.0, "1/rad"),
    ("TA_5_G_SOL", 1.349898221427008771, 0.5, 0.0, 0.0, 3.0, "1"),
)


def _row(key, raw, scale, off, lo, hi, unit):
    v = raw * scale + off
    a, b = lo * scale + off, hi * scale + off
    return (key, v, min(a, b, v), max(a, b, v), True,
            f"{key} [{unit}] [OR params_2D.txt {raw:.4f} * {scale:.4g} + {off:.4g}]")


SG_TABLE: tuple[tuple, ...] = tuple(_row(*r) for r in _RAW)
PHASES = ("st", "sw", "flex_k", "hold_k", "stop_l", "hold_l")


def sg_phases(c: dict, phase, was_contact, contact, swing_init, phi_knee, alpha, dalpha,
              alpha_tgt):
    """One update of the per-leg phase latches (2, 6) -> (phase, sw0, st_st), all 0/1 floats."""
    st, sw, fk, hk, sl, hl = (phase[:, i] > 0.5 for i in range(6))
    was, now = was_contact > 0.5, contact > 0.5
    touch, lift = ~was & now, was & ~now
    st, sw = st | touch, sw & ~touch
    fk, hk, sl, hl = (x & ~touch for x in (fk, hk, sl, hl))
    sw0 = st & (swing_init > 0.5)
    st_st = st & ~sw0
    st, sw, fk = st & ~lift, sw | lift, fk | lift
    sw0, st_st = sw0 & ~lift, st_st & ~lift
    fk0 = fk
    knee_done = sw & fk0 & (phi_knee < c["knee_sw_tgt"])
    fk, hk = fk & ~knee_done, hk | knee_done
    late = sw & ~fk0
    hk = hk & ~(late & (alpha < alpha_tgt))
    sl = sl | (late & (alpha < alpha_tgt + c["alpha_delta"]))
    hl = hl | (late & sl & (dalpha > 0))
    out = jnp.stack([st, sw, fk, hk, sl, hl], axis=1).astype(jnp.float32)
    return out, sw0.astype(jnp.float32), st_st.astype(jnp.float32)


def sg_step(q: dict, phase, was_contact, contact, sensors: Sensors, thigh: float, shank: float):
    """Phases and undelayed excitation (18,) of the sg2015 modules (see module doc)."""
    c = {k[3:]: v for k, v in q.items() if k.startswith("sg.")}
    relu = jax.nn.relu
    ja, jv = sensors.joint_angle, sensors.joint_vel
    th, dth = sensors.trunk_angle, sensors.trunk_angvel
    alpha_w, dalpha = leg_angles(sensors, thigh, shank)
    alpha = alpha_w - th                                      # pelvis frame, as Song's alpha
    dalpha = dalpha - dth
    phi_hip = jnp.pi - ja[jnp.array([0, 3])]
    phi_knee = jnp.pi + ja[jnp.array([1, 4])]
    dphi_knee = jv[jnp.array([1, 4])]
    phi_ankle = 0.5 * jnp.pi - ja[jnp.array([2, 5])]
    alpha_tgt = c["c0"] - c["cv"] * sensors.pelvis_vel[0] - th
    hip_tgt = alpha_tgt + 0.5 * c["knee_tgt"]
    both = (contact[0] > 0.5) & (contact[1] > 0.5)
    r_first = (alpha[0] - alpha_tgt) > (alpha[1] - alpha_tgt)
    swing_init = jnp.stack([both & r_first, both & ~r_first]).astype(jnp.float32)
    phase, sw0, st_st = sg_phases(c, phase, was_contact, contact, swing_init, phi_knee, alpha,
                                  dalpha, alpha_tgt)
    st, sw, fk, hk, sl, hl = (phase[:, i] for i in range(6))
    grf = sensors.grf_heel + sensors.grf_toe
    L, Lc = grf, grf[::-1]
    F = sensors.muscle_force.reshape(2, -1)
    f = {g: F[:, i] for g, i in GROUP_INDEX.items()}
    e = th - c["theta_tgt"]
    hfl3 = st * L * relu(-c["HFL_3_PG"] * e - c["HFL_3_DG"] * dth)
    glu3 = st * L * relu(c["GLU_3_PG"] * e + c["GLU_3_DG"] * dth)
    swg = sw0 * Lc + sw
    da = alpha - alpha_tgt
    ham9 = sl * relu(-c["HAM_9_PG"] * (alpha - (alpha_tgt + c["alpha_delta"])))
    comp = st_st + sw0 * (1.0 - Lc)                           # compliant-leg gate (M1, M2)
    sol1 = st * relu(c["SOL_1_FG"] * f["SOL"])
    S = {
        "HFL": hfl3 + swg * relu(c["HFL_6_PG"] * da + c["HFL_6_DG"] * dalpha)
               + hl * relu(c["HFL_10_PG"] * (phi_hip - hip_tgt)),
        "GLU": glu3 + swg * relu(-c["GLU_6_PG"] * da - c["GLU_6_DG"] * dalpha)
               + hl * relu(-c["GLU_10_PG"] * (phi_hip - hip_tgt)),
        "HAM": c["HAM_3_GLU"] * glu3 + ham9,
        "RF": comp * relu(c["RF_1_FG"] * f["RF"]) + hk * relu(-c["RF_8_DG_knee"] * dphi_knee),
        "VAS": comp * (relu(c["VAS_1_FG"] * f["VAS"]) - relu(c["VAS_2_PG"] * (phi_knee - c["knee_off_st"])))
               + hl * relu(-c["VAS_10_PG"] * (phi_knee - c["knee_tgt"])),
        "BFSH": comp * relu(c["BFSH_2_PG"] * (phi_knee - c["knee_off_st"]))
                + (sw0 * Lc + fk) * relu(-c["BFSH_7_DG_alpha"] * dalpha
                                         + c["BFSH_7_PG"] * (phi_knee - c["knee_sw_tgt"]))
                + hk * relu(c["BFSH_8_DG"] * (dphi_knee - c["knee_off_st"]) * c["BFSH_8_PG"] * da)
                + relu(c["BFSH_9_G_HAM"] * (ham9 - c["BFSH_9_HAM0"]))
                + hl * relu(c["BFSH_10_PG"] * (phi_knee - c["knee_tgt"])),
        "GAS": st * relu(c["GAS_2_FG"] * f["GAS"]),
        "SOL": sol1,
        "TA": relu(c["TA_5_PG"] * (phi_ankle - c["ankle_tgt"])) - st * relu(c["TA_5_G_SOL"] * sol1),
    }
    aux = {"stance": st, "alpha": alpha_w, "dalpha": dalpha + dth, "sg_phase": phase}
    return phase, by_group(S, q, lo=0.01), aux
