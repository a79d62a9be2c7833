"""Reflex *walking* controller (``controller.arch = "reflex_gait"``): Geyer & Herr 2010
(IEEE TNSRE 18:263, "gh2010") or Song & Geyer 2015 (J Physiol 593:3493, modules M1-M5 with RF
and BFSH, "sg2015", in :mod:`mjxgait.spinal.reflex_sg2015`) on the 9 H0918 muscles per leg.

Shared with :mod:`mjxgait.spinal.reflex` (imported, not copied): the muscle groups
(:data:`~mjxgait.spinal.reflex.GROUP_INDEX`), loop delays (hip 5 ms, knee 10 ms, ankle 20 ms) as a
per-muscle output ring buffer (:func:`~mjxgait.spinal.reflex.delay_push`), the smooth stance
(:func:`~mjxgait.spinal.reflex.smooth_stance`) and the parameter-table style.

Per leg i (arrays (2,) [right, left]; c = contralateral leg), with s_i = smooth stance of the
leg load grf_i = heel + toe force [BW], F_m = force / Fmax, l_m = (l_mtu - l_slack)/l_opt
(fibre length, tendon stretch ignored), theta = trunk lean (forward > 0), knee < 0 flexed:

gh2010 (Geyer & Herr 2010 Fig. 3 / Sec. II-C, signs and symbols as in SCONE's
ControllerGH2010.scone and Geyer's ControlParams.m):
  stance  S_SOL += s G_SOL F_SOL;   S_GAS += s G_GAS F_GAS
          S_TA  += G_TA [l_TA - l_off,TA]+ - s G_SOL,TA F_SOL      (TA: stance and swing)
          S_VAS += s (G_VAS F_VAS - k_phi [knee + phi_off]+ * (knee_vel > 0))
                   - DS_i k_bw grf_c                     (knee over-extension, trailing leg)
          balance e = k_p (theta - theta_ref) + k_d dtheta, gated by the leg load
          k_bw s grf_i:  S_GLU, S_HAM += load [e]+ ;  S_HFL += load [-e]+
  double support (DS_i: both legs loaded and leg i behind): S_HFL += dS;  S_GLU -= dS
  swing (1 - s): S_HFL += k_lean (theta_TO - theta_ref) + G_HFL [l_HFL - l_off,HFL]+
                          - G_HAM,HFL [l_HAM - l_off,HAM]+     (theta_TO: lean at take-off)
                 S_HAM += G_HAM F_HAM;  S_GLU += G_GLU F_GLU    (late-swing retraction)
  u = clip(S0 + S, 0, 1), RF and BFSH (absent from GH2010) at their pre-stimulation.

Leg angle alpha (GH/SG convention: angle of the hip->ankle axis to the forward horizontal,
pi/2 = vertical, < pi/2 = foot in front) from trunk lean, hip and knee angles and the model's
thigh and shank lengths (:func:`mjxgait.spinal.leg.leg_angle`, exact two-segment geometry;
Song's code uses the equal-segment approximation hip - knee/2). "Behind" = larger alpha
(osim-rl's swing-leg selection).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxgait.core.errors import ConfigError
from mjxgait.core.params import Param, ParamSpec
from mjxgait.spinal.controller import ControllerBase
from mjxgait.spinal.reflex import (DEFAULT_DELAYS, GROUP_INDEX, delay_buffer, delay_push, delay_ticks,
                     smooth_stance)
from mjxgait.core.types import MUSCLES_PER_LEG, Sensors
from mjxgait.spinal.leg import by_group as _by_group, behind, leg_angles

VARIANTS = ("gh2010", "sg2015")
GROUPS = tuple(GROUP_INDEX)            # HFL GLU HAM RF VAS SOL TA GAS BFSH

# Sources: [GH] Geyer & Herr 2010 as SCONE's ControllerGH2010.scone (opensim-org/SCONE
# scenarios/Tutorials/data, v8, whose comments name the GH2010 symbols) gives them;
# [GHc] H. Geyer's ControlParams.m (2006, the model's Matlab parameter file, public copy in
# nathantim/amputee_gait_simulation IntactModel/ControlParams.m); [OR] Song's osim-rl
# loco_reflex_song2019 (pre_stim 0.01, contact at 0.1 BW); [P] project choice.
COMMON_TABLE: tuple[tuple, ...] = (
    ("stance.threshold", 0.1, 0.01, 0.5, True, "leg load of contact [BW] [GH stance_load_threshold; OR]"),
    ("stance.width", 0.02, 0.002, 0.1, False, "half width of the smooth stance blend [BW] [P]"),
)
GH_PRESTIM = {"HFL": 0.05, "GLU": 0.05, "HAM": 0.05, "VAS": 0.09, "SOL": 0.01, "TA": 0.01,
              "GAS": 0.01, "RF": 0.01, "BFSH": 0.01}   # [GH] S0 (S_0,BAL 0.05, S_0,VAS 0.09); RF/BFSH [OR]
GH_TABLE: tuple[tuple, ...] = (
    ("sol_force", 1.2, 0.0, 5.0, True, "G_SOL [1] [GH, GHc]"),
    ("gas_force", 1.1, 0.0, 5.0, True, "G_GAS [GH, GHc]"),
    ("sol_ta", 0.4, 0.0, 3.0, True, "G_SOL,TA [GHc GainSOLTA; SCONE uses 0.3]"),
    ("ta_length", 1.1, 0.0, 5.0, True, "G_TA [1/l_opt] [GH, GHc]"),
    ("ta_offset", 0.71, 0.3, 1.5, True, "l_off,TA [l_opt] [GH]"),
    ("vas_force", 1.15, 0.0, 5.0, True, "G_VAS [GH]"),
    ("knee_overext", 2.0, 0.0, 10.0, True, "k_phi [1/rad] [GHc GainKneeOverExt]"),
    ("knee_offset", 0.1745, 0.0, 0.6, True, "knee flexion below which VAS is inhibited, "
     "pi - phi_k,off [rad] (10 deg) [GHc kneeAngleOffset; GH pos_max -0.175]"),
    ("kp", 1.91, 0.0, 10.0, True, "k_p trunk balance [1/rad] [GH]"),
    ("kd", 0.2, 0.0, 2.0, True, "k_d [s/rad] [GHc SpeedGainGG; GH SCONE 0.25]"),
    ("theta_ref", 0.105, -0.2, 0.4, True, "theta_ref trunk lean [rad] (6 deg) [GH, GHc]"),
    ("k_bw", 1.2, 0.0, 5.0, True, "k_bw load gain [1/BW] [GHc Kbw]"),
    ("delta_s", 0.25, 0.0, 1.0, True, "dS double-support HFL+/GLU- [GH, GHc]"),
    ("hfl_length", 0.35, 0.0, 5.0, True, "G_HFL swing [1/l_opt] [GH]"),
    ("hfl_offset", 0.60, 0.3, 1.5, True, "l_off,HFL [l_opt] [GH]"),
    ("k_lean", 1.15, 0.0, 5.0, True, "k_lean [1/rad] [GH]"),
    ("ham_hfl", 4.0, 0.0, 10.0, True, "G_HAM,HFL swing HFL inhibition [1/l_opt] [GH]"),
    ("ham_offset", 0.85, 0.3, 1.5, True, "l_off,HAM [l_opt] [GH]"),
    ("ham_force", 0.65, 0.0, 3.0, True, "G_HAM swing [1] [GH]"),
    ("glu_force", 0.40, 0.0, 3.0, True, "G_GLU swing [1] [GH]"),
)


def _entries(prefix: str, table) -> list[Param]:
    pre = f"{prefix}." if prefix else ""
    return [Param(pre + k, float(d), float(lo), float(hi), bool(fr), doc)
            for k, d, lo, hi, fr, doc in table]


def reflex_gait_spec(variant: str = "gh2010", prefix: str = "reflex") -> ParamSpec:
    """Parameters of ``variant``: ``{prefix}.stance.*``, ``{prefix}.prestim.<GROUP>`` and
    ``{prefix}.gh.*`` (gh2010) or ``{prefix}.sg.*`` (sg2015, :mod:`mjxgait.spinal.reflex_sg2015`)."""
    if variant not in VARIANTS:
        raise ValueError(f"reflex_gait variant must be one of {VARIANTS}, got {variant!r}")
    if variant == "gh2010":
        pres, table, sub = GH_PRESTIM, GH_TABLE, "gh"
    else:
        from mjxgait.spinal.reflex_sg2015 import SG_PRESTIM, SG_TABLE
        pres, table, sub = SG_PRESTIM, SG_TABLE, "sg"
    rows = list(COMMON_TABLE)
    rows += [(f"prestim.{g}", pres[g], 0.0, 0.5, True, "S0 pre-stimulation " +
              ("[GH]" if variant == "gh2010" else "[OR pre_stim]")) for g in GROUPS]
    rows += [(f"{sub}.{k}", *r) for k, *r in table]
    return ParamSpec(tuple(_entries(prefix, rows)))


def unpack(spec: ParamSpec, p) -> dict:
    """Full vector (n_all,) -> {key without prefix: value (...,)}, read by name."""
    p = jnp.asarray(p, jnp.float32)
    if p.shape[-1] != spec.n_all:
        raise ValueError(f"reflex_gait parameter vector has {p.shape[-1]} entries, expected {spec.n_all}")
    v = spec.view(p)
    return {n.split(".", 1)[1]: v[n] for n in spec.names}


# -- GH2010 ---------------------------------------------------------------------------------------
def gh_drive(q: dict, sensors: Sensors, theta_to, thigh: float, shank: float):
    """Undelayed gh2010 excitation (18,) in [0, 1] and internal signals (see module doc)."""
    grf = sensors.grf_heel + sensors.grf_toe
    s = smooth_stance(grf, q["stance.threshold"], q["stance.width"])
    sw, grf_c = 1.0 - s, grf[::-1]
    alpha, dalpha = leg_angles(sensors, thigh, shank)
    ds = s * s[::-1] * behind(alpha)                                   # trailing leg in DS
    F = sensors.muscle_force.reshape(2, -1)
    L = sensors.muscle_length.reshape(2, -1)
    f = {g: F[:, i] for g, i in GROUP_INDEX.items()}
    ln = {g: L[:, i] for g, i in GROUP_INDEX.items()}
    knee, knee_vel = sensors.joint_angle[jnp.array([1, 4])], sensors.joint_vel[jnp.array([1, 4])]
    relu = jax.nn.relu
    g = {k[3:]: v for k, v in q.items() if k.startswith("gh.")}
    e = g["kp"] * (sensors.trunk_angle - g["theta_ref"]) + g["kd"] * sensors.trunk_angvel
    load = g["k_bw"] * s * grf
    over = relu(knee + g["knee_offset"]) * (knee_vel > 0)
    S = {
        "SOL": s * g["sol_force"] * f["SOL"],
        "GAS": s * g["gas_force"] * f["GAS"],
        "TA": g["ta_length"] * relu(ln["TA"] - g["ta_offset"]) - s * g["sol_ta"] * f["SOL"],
        "VAS": s * (g["vas_force"] * f["VAS"] - g["knee_overext"] * over) - ds * g["k_bw"] * grf_c,
        "GLU": load * relu(e) - ds * g["delta_s"] + sw * g["glu_force"] * f["GLU"],
        "HAM": load * relu(e) + sw * g["ham_force"] * f["HAM"],
        "HFL": load * relu(-e) + ds * g["delta_s"]
               + sw * (g["k_lean"] * (theta_to - g["theta_ref"])
                       + g["hfl_length"] * relu(ln["HFL"] - g["hfl_offset"])
                       - g["ham_hfl"] * relu(ln["HAM"] - g["ham_offset"])),
    }
    aux = {"stance": s, "double_support": ds, "alpha": alpha, "dalpha": dalpha, "trunk_error": e}
    return _by_group(S, q), aux


# -- controller ------------------------------------------------------------------------------------
class GaitReflexState(NamedTuple):
    """buffer: (D, 18) past outputs, newest first; contact: (2,) last tick's contact (0/1);
    theta_to: (2,) trunk lean at the last take-off [rad] (gh2010); phase: (2, 6) sg2015 latches
    (st, sw, flex_k, hold_k, stop_l, hold_l), unused by gh2010."""

    buffer: jax.Array
    contact: jax.Array
    theta_to: jax.Array
    phase: jax.Array


@dataclass(frozen=True)
class GaitReflexController(ControllerBase):
    """Reflex walking :class:`~mjxgait.core.controller.Controller`;
    ``step(p, state, sensors, t) -> (state, u (18,), aux)``.

    variant: "gh2010" | "sg2015"; spec: :func:`reflex_gait_spec` of that variant (default;
    any order, read by name);
    dt: control tick [s]; delays: joint -> loop delay [s] pairs or None; thigh/shank
    (keyword-only, required): the model's segment lengths [m] for the leg angle
    (:class:`mjxgait.body.model.BodyFacts`).
    """

    variant: str = "gh2010"
    spec: ParamSpec | None = None
    dt: float = 0.005
    delays: tuple[tuple[str, float], ...] | None = tuple(DEFAULT_DELAYS.items())
    thigh: float = field(kw_only=True)
    shank: float = field(kw_only=True)

    def __post_init__(self):
        ref = reflex_gait_spec(self.variant)
        if self.spec is None:
            object.__setattr__(self, "spec", ref)
        keys = sorted(n.split(".", 1)[-1] for n in self.spec.names)
        want = sorted(n.split(".", 1)[-1] for n in ref.names)
        if keys != want:
            raise ValueError(f"GaitReflexController.spec must be reflex_gait_spec({self.variant!r}, "
                             "prefix) (possibly with fixed/defaults changed)")

    @property
    def ticks(self) -> tuple[int, ...]:
        return delay_ticks(self.dt, dict(self.delays) if self.delays else None)

    def init(self, p) -> GaitReflexState:
        """Both legs latched in stance with no contact seen yet (a leg that starts in the air
        keeps stance until it lands instead of "lifting off"), buffer at the
        pre-stimulations, theta_TO = theta_ref."""
        q = unpack(self.spec, p)
        leg = jnp.zeros(len(MUSCLES_PER_LEG), jnp.float32)
        for g, i in GROUP_INDEX.items():
            leg = leg.at[i].set(q[f"prestim.{g}"])
        lo = 0.01 if self.variant == "sg2015" else 0.0
        u0 = jnp.clip(jnp.concatenate([leg, leg]), lo, 1.0)
        th = q.get("gh.theta_ref", jnp.float32(0.0))
        phase = jnp.zeros((2, 6), jnp.float32).at[:, 0].set(1.0)
        return GaitReflexState(delay_buffer(u0, self.ticks), jnp.zeros(2, jnp.float32),
                               jnp.broadcast_to(th, (2,)).astype(jnp.float32), phase)

    def step(self, p, state: GaitReflexState, sensors: Sensors, t):
        q = unpack(self.spec, p)
        grf = sensors.grf_heel + sensors.grf_toe
        contact = (grf > q["stance.threshold"]).astype(jnp.float32)
        if self.variant == "gh2010":
            lift = (state.contact > 0.5) & (contact < 0.5)
            theta_to = jnp.where(lift, sensors.trunk_angle, state.theta_to)
            u_now, aux = gh_drive(q, sensors, theta_to, self.thigh, self.shank)
            phase = state.phase
        else:
            from mjxgait.spinal.reflex_sg2015 import sg_step
            phase, u_now, aux = sg_step(q, state.phase, state.contact, contact, sensors,
                                        self.thigh, self.shank)
            theta_to = state.theta_to
        buf, u = delay_push(state.buffer, u_now, self.ticks)
        return GaitReflexState(buf, contact, theta_to, phase), u, aux


def make_from_options(opts: dict, dt: float, body) -> GaitReflexController:
    """Controller from ``controller.options`` {variant: "gh2010"|"sg2015", delays: bool};
    segment lengths from ``body`` (the model's :class:`mjxgait.body.model.BodyFacts`). Bad
    options -> ConfigError."""
    opts = dict(opts)
    variant = opts.pop("variant", "gh2010")
    delays = opts.pop("delays", True)
    if opts:
        raise ConfigError(f"controller.options: reflex_gait takes only 'variant' and 'delays', got {sorted(opts)}")
    if variant not in VARIANTS:
        raise ConfigError(f"controller.options.variant must be one of {VARIANTS}, got {variant!r}")
    if not isinstance(delays, bool):
        raise ConfigError(f"controller.options.delays must be true/false, got {delays!r}")
    return GaitReflexController(variant=variant, dt=dt, thigh=body.thigh, shank=body.shank,
                                delays=tuple(DEFAULT_DELAYS.items()) if delays else None)


def from_config(opts: dict, ctx) -> GaitReflexController:
    """Registry factory (``controller.arch = "reflex_gait"``), see :func:`make_from_options`."""
    return make_from_options(opts, ctx.dt, ctx.needs_body("reflex_gait"))
