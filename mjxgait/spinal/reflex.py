"""Reflex balance controller (thesis §2.5, §5.5, Fig. 2.6 / 5.32): stance modules M1, M3, M5
of Song & Geyer 2015 plus the thesis's ground reflexes on the hip muscles.

Seven reflex groups (thesis §5.5) per leg, mapped onto the H0918 muscles as data
(:data:`GROUP_MUSCLE`); GAS (gastroc) and BFSH (bifemsh) are driven as documented there.

Per leg ``i`` (both legs share every parameter, thesis §5.5 "control of right and left leg
is the same"), with stance ``s_i``, load ``L_i`` and muscle force ``F`` (/Fmax), length
``l`` ((l - lslack)/lopt), trunk error ``e = (theta - theta_tgt) + K_dt * dtheta/dt``:

  M1 compliant leg (positive force feedback, Song & Geyer M1 / Geyer & Herr 2010):
      S_GLU, S_VAS, S_SOL, S_GAS  +=  s_i * G_m * F_m
  M1 toe-standing when falling forward (thesis §2.5.1, §3.4.2.5: FF excites extensors):
      S_SOL, S_GAS  +=  s_i * W_ff_m * FF
  M3 trunk balance on hip muscles (Song & Geyer M3 in the signed, Geyer & Herr 2010 form):
      S_GLU  +=  L_i * Kp_GLU * e          S_HFL  -=  L_i * Kp_HFL * e
      S_HAM  +=  G_HAM_GLU * (L_i * Kp_GLU * e)      S_RF += G_RF_HFL * (-L_i * Kp_HFL * e)
  ground reflexes on hip muscles (thesis §2.5.1): heel excites HFL, inhibits GLU/HAM; toe
  excites GLU/HAM:
      S_HFL += W_gb_hfl GB_i;  S_GLU += W_gf_glu GF_i - W_gb_glu GB_i;  S_HAM likewise
  M5 ankle (Song & Geyer M5): TA length feedback, SOL -> TA inhibition in stance, and the
  thesis's fall-backward sensor on the ankle flexor (§3.4.2.5: FB excites flexors):
      S_TA  +=  G_TA [l_TA - l_off]+  -  s_i * G_SOL_TA * F_SOL  +  W_fb_ta * FB
  BFSH (no stance module in Song & Geyer; M2 omitted by the thesis): S_BFSH += G_BFSH_HAM *
  (HAM reflex drive), default 0, i.e. pre-stimulation only.

  u = clip(S0_m + sum of arcs, 0, 1)   ("muscle groups receive excitation as a sum of inputs
  from each corresponding arc", §5.5), then each muscle is delayed by its loop delay.

Sensory neurons (Eq. 2.9 with theta = alpha0/alpha + theta0, alpha0 = 6, §2.3.3.1; the
network's :func:`mjxgait.spinal.neurons.exteroceptors`, here with K_dt a parameter):
  GB_i = SN(grf_heel_i), GF_i = SN(grf_toe_i) with the SNG pair; FF = SN(phi), FB = SN(-phi),
  phi = trunk_angle + K_dt * trunk_angvel (absolute lean, as the CPG's fall sensors), with the
  SNF pair. The thesis shares these SN parameters with the CPG network (§5.5); this module
  owns its own copies (``{prefix}.sn_ground.*``, ``{prefix}.sn_fall.*``) so that it stays
  independent of ``network.py``; a combined network may tie them.

Stance: s_i = smoothstep of the leg's heel + toe force around ``thr`` +- ``width`` [BW]
(C1, differentiable, exactly 0 in swing and 1 in firm stance), load
L_i = s_i * min(grf_i, LOAD_MAX) in body weights (Song & Geyer scale M3 by the ipsilateral
load).

Delays (Geyer & Herr 2010 / Song & Geyer 2015 loop delays): hip muscles 5 ms, knee 10 ms,
ankle 20 ms, applied to each muscle's output through a ring buffer in the state (the reflex
is computed from sensors at t and released at t + delay of the target muscle's joint). This
equals delaying each loop's sensors where sensor and target share a joint (M1, M5); the
trunk/ground arcs take the delay of their target (5 ms on hip muscles, 20 ms for FF -> SOL,
FB -> TA), an approximation of Song & Geyer's separate sensor delays. ``delays=None``: none.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.core.errors import ConfigError
from mjxgait.core.params import Param, ParamSpec
from mjxgait.core.types import MUSCLES_PER_LEG, N_MUSCLES, Sensors
from mjxgait.spinal.controller import ControllerBase
from mjxgait.spinal.neurons import exteroceptors

# -- muscle groups (data) -------------------------------------------------------------------
#: thesis §5.5 groups (OpenSim muscles listed there) -> H0918 muscle, plus GAS and BFSH.
GROUP_MUSCLE: dict[str, str] = {
    "HFL": "iliopsoas", "GLU": "glut_max", "HAM": "hamstrings", "RF": "rect_fem",
    "VAS": "vasti", "SOL": "soleus", "TA": "tib_ant",
    "GAS": "gastroc",    # project choice: own force feedback + FF like SOL (Geyer & Herr 2010)
    "BFSH": "bifemsh",   # project choice: follows HAM's reflex drive with a gain (default 0)
}
THESIS_GROUPS: tuple[str, ...] = ("HFL", "GLU", "HAM", "RF", "VAS", "SOL", "TA")
#: group -> index within one leg's 9 muscles (MUSCLES_PER_LEG order)
GROUP_INDEX: dict[str, int] = {g: MUSCLES_PER_LEG.index(m) for g, m in GROUP_MUSCLE.items()}
#: group -> joint whose loop delay applies
GROUP_JOINT: dict[str, str] = {"HFL": "hip", "GLU": "hip", "HAM": "hip", "RF": "hip",
                               "VAS": "knee", "BFSH": "knee", "GAS": "ankle", "SOL": "ankle",
                               "TA": "ankle"}
#: loop delays [s] (Geyer & Herr 2010: hip 5 ms, knee 10 ms, ankle 20 ms)
DEFAULT_DELAYS: dict[str, float] = {"hip": 0.005, "knee": 0.010, "ankle": 0.020}

LOAD_MAX = 1.5       # [body weights] cap on the load factor of M3 (impact peaks)
SNG_ALPHA_PER_N = 0.03  # Table B.2 SNG slope [1/N]; times the body weight [N] -> [1/BW]

# -- parameters -------------------------------------------------------------------------------
# (name, default, lower, upper, free, doc). Sources: [T] thesis, [GH] Geyer & Herr 2010,
# [SG] Song & Geyer 2015 as in osim-rl's loco_reflex_song2019 defaults, [P] project choice.
_TABLE: tuple[tuple, ...] = (
    ("trunk.target", 0.105, -0.3, 0.4, True, "target trunk lean theta_tgt [rad] (6 deg) [GH]"),
    ("trunk.k_dt", 0.03, 0.0, 0.5, True, "K_dt: FF/FB = angle + K_dt*ang.vel [s] [T §3.4.2.5]"),
    ("stance.threshold", 0.05, 0.005, 0.5, True, "leg load of half stance [BW] [P]"),
    ("stance.width", 0.03, 0.002, 0.2, False, "half width of the stance blend [BW] [P]"),
    ("sn_ground.alpha", None, 1.0, 200.0, True,       # default: reflex_spec(body_weight=...)
     "SNG slope [1/BW] = 0.03/N * body weight [T Table B.2]"),
    ("sn_ground.theta0", 0.0, -0.5, 1.0, True, "SNG theta0 [BW] [T Table B.2]"),
    ("sn_fall.alpha", 51.184, 1.0, 1000.0, True, "SNF slope [1/rad] [T Table B.2]"),
    ("sn_fall.theta0", -0.025556, -0.3, 0.3, True, "SNF theta0 [rad] [T Table B.2]"),
    # pre-stimulations S0 [GH]: HFL/GLU/HAM 0.05, VAS 0.09, others 0.01
    ("prestim.HFL", 0.05, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.GLU", 0.05, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.HAM", 0.05, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.RF", 0.01, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.VAS", 0.09, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.BFSH", 0.01, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.GAS", 0.01, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.SOL", 0.01, 0.0, 0.5, True, "S0 [GH]"),
    ("prestim.TA", 0.01, 0.0, 0.5, True, "S0 [GH]"),
    # M1 positive force feedback [1 per Fmax]
    ("m1.glu_force", 0.5, 0.0, 3.0, True, "G_GLU [SG: 0.2..1.0]"),
    ("m1.vas_force", 1.15, 0.0, 3.0, True, "G_VAS [GH]"),
    ("m1.sol_force", 1.2, 0.0, 3.0, True, "G_SOL [GH]"),
    ("m1.gas_force", 1.1, 0.0, 3.0, True, "G_GAS [GH]"),
    ("m1.ff_sol", 0.3, 0.0, 2.0, True, "FF -> SOL toe-standing [T §2.5.1; weight P]"),
    ("m1.ff_gas", 0.3, 0.0, 2.0, True, "FF -> GAS toe-standing [T §2.5.1; weight P]"),
    # M3 trunk balance [1/rad], HAM/RF couplings [1]
    ("m3.glu_trunk", 0.5, 0.0, 5.0, True, "Kp_GLU [SG]"),
    ("m3.hfl_trunk", 1.0, 0.0, 5.0, True, "Kp_HFL [SG]"),
    ("m3.ham_glu", 1.0, 0.0, 3.0, True, "HAM follows GLU's trunk drive [SG]"),
    ("m3.rf_hfl", 0.0, 0.0, 3.0, True, "RF follows HFL's trunk drive [P]"),
    # ground reflexes on hip muscles [T §2.5.1; weights P]
    ("ground.gb_hfl", 0.2, 0.0, 2.0, True, "heel -> HFL excitation"),
    ("ground.gb_glu", 0.1, 0.0, 2.0, True, "heel -| GLU inhibition"),
    ("ground.gb_ham", 0.1, 0.0, 2.0, True, "heel -| HAM inhibition"),
    ("ground.gf_glu", 0.2, 0.0, 2.0, True, "toe -> GLU excitation"),
    ("ground.gf_ham", 0.2, 0.0, 2.0, True, "toe -> HAM excitation"),
    # M5 ankle
    ("m5.ta_length", 1.1, 0.0, 5.0, True, "G_TA [1/lopt] [GH]"),
    ("m5.ta_length_offset", 0.71, 0.3, 1.5, True, "l_off,TA [lopt] [GH]"),
    ("m5.sol_ta", 0.4, 0.0, 3.0, True, "G_SOL,TA inhibition [SG]"),
    ("m5.fb_ta", 0.3, 0.0, 2.0, True, "FB -> TA [T §3.4.2.5; weight P]"),
    # BFSH
    ("bfsh.from_ham", 0.0, 0.0, 2.0, True, "BFSH follows HAM's reflex drive [P]"),
)
PARAM_KEYS: tuple[str, ...] = tuple(r[0] for r in _TABLE)
_KEY_INDEX = {k: i for i, k in enumerate(PARAM_KEYS)}


#: upper bound of ``m5.ta_length`` for the reflexes alone (standing, :class:`ReflexController`):
#: TA length is the only ankle-angle feedback of quiet stance with rigid tendons (why and the
#: ankle stiffnesses: docs/design-notes.md). The CPG networks keep the table's 5.
STANDING_TA_LENGTH_MAX = 50.0


def reflex_spec(prefix: str = "reflex", ta_length_max: float | None = None, *,
                body_weight: float) -> ParamSpec:
    """All reflex parameters, named ``{prefix}.{key}`` in :data:`PARAM_KEYS` order.

    The full vector of this spec (``n_all`` = len(PARAM_KEYS)) in that order is what
    :func:`reflex_excitation` reads; a larger spec gathers it by name
    (``spec.view(p).vector([f"{prefix}.{k}" for k in PARAM_KEYS])``).
    ``ta_length_max``: replaces the upper bound of ``m5.ta_length`` (default: the table's).
    ``body_weight`` [N]: the model's (:class:`mjxgait.body.model.BodyFacts`); converts the
    Table B.2 SNG slope (0.03/N) to body weights (gait2d: 731.15 N -> 21.93 /BW).
    """
    pre = f"{prefix}." if prefix else ""
    bw = float(body_weight)
    rows = [(k, SNG_ALPHA_PER_N * bw if d is None else d, lo,
             ta_length_max if (k == "m5.ta_length" and ta_length_max) else hi, fr, doc)
            for k, d, lo, hi, fr, doc in _TABLE]
    return ParamSpec(tuple(Param(pre + k, float(d), float(lo), float(hi), bool(fr), doc)
                           for k, d, lo, hi, fr, doc in rows))


def _unpack(p) -> dict:
    p = jnp.asarray(p, jnp.float32)
    if p.shape[-1] != len(PARAM_KEYS):
        raise ValueError(f"reflex parameter vector has {p.shape[-1]} entries, expected {len(PARAM_KEYS)}")
    return {k: p[..., i] for k, i in _KEY_INDEX.items()}


# -- stance -----------------------------------------------------------------------------------
def stance_from_grf(p, sensors: Sensors):
    """Smooth stance in [0, 1] per leg (2,) [right, left] from heel + toe force [BW].

    Smoothstep x^2 (3 - 2x) of x = (grf - thr + width) / (2 width) clipped to [0, 1]: C1, so
    differentiable, exactly 0 in swing (grf < thr - width) and exactly 1 in firm stance.
    """
    q = _unpack(p)
    return smooth_stance(sensors.grf_heel + sensors.grf_toe, q["stance.threshold"], q["stance.width"])


def smooth_stance(grf, threshold, width):
    """C1 smoothstep of leg load ``grf`` [BW] around ``threshold`` +- ``width`` -> [0, 1]."""
    x = jnp.clip((grf - threshold + width) / (2.0 * width), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


# -- delays ------------------------------------------------------------------------------------
def delay_ticks(dt: float, delays: dict[str, float] | None = DEFAULT_DELAYS) -> tuple[int, ...]:
    """Per-muscle (18,) delay in control ticks (static ints), MUSCLE_NAMES order."""
    per_leg = [0] * len(MUSCLES_PER_LEG)
    if delays:
        for g, j in GROUP_JOINT.items():
            per_leg[GROUP_INDEX[g]] = int(round(delays[j] / dt))
    return tuple(per_leg * 2)


class ReflexState(NamedTuple):
    """buffer: (D, 18) past reflex outputs, newest first; D = max delay ticks + 1."""

    buffer: jax.Array


def reflex_init(p, ticks: tuple[int, ...]) -> ReflexState:
    """Buffer filled with the clipped pre-stimulations (a quiet, tonic start)."""
    q = _unpack(p)
    leg = jnp.zeros(len(MUSCLES_PER_LEG), jnp.float32)
    for g, i in GROUP_INDEX.items():
        leg = leg.at[i].set(q[f"prestim.{g}"])
    return ReflexState(delay_buffer(jnp.clip(jnp.concatenate([leg, leg]), 0.0, 1.0), ticks))


def delay_buffer(u0, ticks: tuple[int, ...]) -> jax.Array:
    """(max(ticks) + 1, 18) ring buffer filled with the excitation ``u0`` (18,)."""
    return jnp.tile(jnp.asarray(u0, jnp.float32)[None], (max(ticks) + 1, 1))


def delay_push(buffer, u_now, ticks: tuple[int, ...] | None):
    """Push ``u_now`` (18,) into ``buffer`` (newest first) -> (buffer, u (18,)) where muscle
    ``m`` gets the value pushed ``ticks[m]`` ticks ago (``None``: no delay)."""
    buf = jnp.concatenate([u_now[None], buffer[:-1]], axis=0)
    if ticks is None:
        ticks = (0,) * N_MUSCLES
    if max(ticks) >= buf.shape[0]:
        raise ValueError(f"delay of {max(ticks)} ticks needs a buffer of {max(ticks) + 1} rows")
    return buf, buf[np.asarray(ticks), np.arange(N_MUSCLES)]


# -- the reflex arcs ---------------------------------------------------------------------------
def reflex_drive(p, sensors: Sensors, stance=None):
    """Undelayed reflex excitation (18,) in [0, 1] and a dict of internal signals.

    ``stance``: optional (2,) in [0, 1]; default :func:`stance_from_grf`.
    """
    q = _unpack(p)
    s = stance_from_grf(p, sensors) if stance is None else jnp.asarray(stance, jnp.float32)
    grf = sensors.grf_heel + sensors.grf_toe
    load = s * jnp.clip(grf, 0.0, LOAD_MAX)                                  # (2,)
    F = sensors.muscle_force.reshape(2, -1)                                  # (2, 9)
    L = sensors.muscle_length.reshape(2, -1)
    f = {g: F[:, i] for g, i in GROUP_INDEX.items()}

    ext = exteroceptors(sensors, q["sn_fall.alpha"], q["sn_fall.theta0"], q["sn_ground.alpha"],
                        q["sn_ground.theta0"], q["trunk.k_dt"])             # §3.4.2.5
    gb, gf, ff, fb = ext["GB"], ext["GF"], ext["FF"], ext["FB"]             # (2,) (2,) () ()
    e = (sensors.trunk_angle - q["trunk.target"]) + q["trunk.k_dt"] * sensors.trunk_angvel

    glu_trunk = load * q["m3.glu_trunk"] * e                                # M3, signed
    hfl_trunk = -load * q["m3.hfl_trunk"] * e
    S = {
        "GLU": s * q["m1.glu_force"] * f["GLU"] + glu_trunk
               + q["ground.gf_glu"] * gf - q["ground.gb_glu"] * gb,
        "VAS": s * q["m1.vas_force"] * f["VAS"],
        "SOL": s * (q["m1.sol_force"] * f["SOL"] + q["m1.ff_sol"] * ff),
        "GAS": s * (q["m1.gas_force"] * f["GAS"] + q["m1.ff_gas"] * ff),
        "HFL": hfl_trunk + q["ground.gb_hfl"] * gb,
        "HAM": q["m3.ham_glu"] * glu_trunk + q["ground.gf_ham"] * gf - q["ground.gb_ham"] * gb,
        "RF": q["m3.rf_hfl"] * hfl_trunk,
        "TA": q["m5.ta_length"] * jnp.maximum(L[:, GROUP_INDEX["TA"]] - q["m5.ta_length_offset"], 0.0)
              - s * q["m5.sol_ta"] * f["SOL"] + q["m5.fb_ta"] * fb,
    }
    S["BFSH"] = q["bfsh.from_ham"] * S["HAM"]
    cols = [None] * len(MUSCLES_PER_LEG)
    for g, i in GROUP_INDEX.items():
        cols[i] = q[f"prestim.{g}"] + S[g]
    u = jnp.clip(jnp.stack(cols, axis=-1).reshape(N_MUSCLES), 0.0, 1.0)    # (18,) R then L
    aux = {"stance": s, "load": load, "gb": gb, "gf": gf,
           "ff": ff, "fb": fb, "trunk_error": e}
    return u, aux


def reflex_excitation(p, state: ReflexState, sensors: Sensors, stance=None,
                      ticks: tuple[int, ...] | None = None):
    """One control tick: ``(state, u (18,), aux)``; u in [0, 1], MUSCLE_NAMES order.

    ``ticks``: static per-muscle delays in ticks (from :func:`delay_ticks`); must match the
    buffer built by :func:`reflex_init`. Default: no delay (buffer row 0).
    """
    u_now, aux = reflex_drive(p, sensors, stance)
    buf, u = delay_push(state.buffer, u_now, ticks)
    return ReflexState(buf), u, aux


@dataclass(frozen=True)
class ReflexController(ControllerBase):
    """Reflexes alone driving the body (thesis §5.5 standing balance); a
    :class:`~mjxgait.core.controller.Controller`.

    spec: :func:`reflex_spec` (any ``prefix``; for standing with ``ta_length_max =``
    :data:`STANDING_TA_LENGTH_MAX`), in any order (read by name); dt: control tick [s];
    delays: joint -> loop delay [s] as a tuple of pairs (hashable) or None for no delay.
    aux: see :func:`reflex_drive`.
    """

    spec: ParamSpec
    dt: float = 0.005
    delays: tuple[tuple[str, float], ...] | None = tuple(DEFAULT_DELAYS.items())

    def __post_init__(self):
        key = PARAM_KEYS[0]
        pre = [n[:-len(key)] for n in self.spec.names if n.endswith(key)]
        want = {f"{pre[0]}{k}" for k in PARAM_KEYS} if len(pre) == 1 else None
        if self.spec.n_all != len(PARAM_KEYS) or set(self.spec.names) != want:
            raise ValueError("ReflexController.spec must be reflex_spec(prefix) (possibly with "
                             "fixed/defaults changed or reordered)")
        object.__setattr__(self, "_idx", self.spec.indices(pre[0] + k for k in PARAM_KEYS))

    @property
    def ticks(self) -> tuple[int, ...]:
        return delay_ticks(self.dt, dict(self.delays) if self.delays else None)

    def _canonical(self, p):
        """The vector in :data:`PARAM_KEYS` order (what :func:`reflex_excitation` reads)."""
        return jnp.asarray(p)[..., self._idx]

    def init(self, p) -> ReflexState:
        return reflex_init(self._canonical(p), self.ticks)

    def step(self, p, state: ReflexState, sensors: Sensors, t):
        state, u, aux = reflex_excitation(self._canonical(p), state, sensors, None, self.ticks)
        return state, u, aux


def from_config(opts: dict, ctx) -> ReflexController:
    """Registry factory (``controller.arch = "reflex"``): option ``delays`` (bool, default
    true); the SNG slope in body weights of the model (``ctx.body``)."""
    opts = dict(opts)
    delays = opts.pop("delays", True)
    if opts:
        raise ConfigError(f"controller.options: reflex takes only 'delays', got {sorted(opts)}")
    bw = ctx.needs_body("reflex").body_weight
    return ReflexController(spec=reflex_spec(ta_length_max=STANDING_TA_LENGTH_MAX, body_weight=bw),
                            dt=ctx.dt, delays=tuple(DEFAULT_DELAYS.items()) if delays else None)
