"""SCONE's gait-state reflex controller (``controller.arch = "scone_gait"``): the
``GaitStateController`` with per-state ``ReflexController`` children, exactly as SCONE's
regression case ``f0914m.GH2010v7.S10CW.D10`` configures it (its ``config.scone``,
signature "GH2010v7", Geyer & Herr 2010 in SCONE's reflex vocabulary). Both legs share
every parameter. Muscles are found by name through a map, so any muscle set that has the
seven SCONE targets works (H0914: 7 per leg; gait2d/H0918: 9 per leg).

Sources. [S] = opensim-org/SCONE at commit 02840feee25d4a243beb3977c35bb144e49b4f64
(2019-04-18). That commit moved the case to
``resources/unittestdata/simulation_test/f0914m.GH2010v7.S10CW.D10/``. The case files are
the same blobs there as at 83d81e6cfcab (2020-06-16), the last commit before 76dcc645
removed them; that later commit is the one the h0914 converter cites. File paths are under
``src/sconelib/scone/`` unless they say otherwise; ``:n`` is a line number at [S].
[spot] = tgeijten/spot at 6f7263999de2638eda3070df5fefb646cd1955e1 (SCONE's
``submodules/spot`` at [S]). [C] = the case's config.scone. Up to 83d81e6 and at HEAD
(6c8e8e3e, 2021) these equations are the same for [C]. Two things change. The thresholds
move into LegState. The rectification of a MuscleReflex term moves from [K (S - S0)]+
to K [S - S0]+ (MuscleReflex.h at 83d81e6); that matters only for a negative gain on a
term with allow_neg = 0, which [C] does not have (its MuscleReflexes have no KV).

Gait state of leg i, with c = the other leg (controllers/GaitStateController.cpp):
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
Parameter names (Reflex.cpp:46-57 GetParName, MuscleReflex.cpp:27-28, DofReflex.cpp:28-29,
ConditionalMuscleReflex.cpp:26; [spot] spot/par_io.cpp:30-41, spot/par_tools.h:7-23):
  "S<mask>." + target ["-" + source] + "." + key. The condition bound is named
  "S<mask>." + target ["-" + source] + "-" + dof + ".pos_max".
  Only a value written ``~mean<lo,hi>`` is an optimised parameter. A plain number such as
  ``P0 = -0.105`` in stance, or the delays, is a constant ([spot] par_io.cpp:38-40). A key
  the config does not give keeps its default and is no parameter (par_tools.h:22).

This module's spec is ``scone.`` + the SCONE name, one to one (:func:`par_name`). It has
SCONE's 29 free parameters of [C], the 29 controller lines of 2846_0.518_0.517.par, plus 6
constants as fixed entries: the three stance P0 = -0.105 and the three sagittal thresholds.
The seven ``<dof>.offset`` lines of a .par belong to the initial state
(ModelOpenSim3.cpp:204-216), not to this controller (:mod:`mjxgait.core.par_file`).

Where this body differs from SCONE's, these are the choices:
  - load_i = (heel + toe vertical force) / BW (:class:`~mjxgait.core.types.Sensors`), not the
    norm of the 3-D contact force: horizontal friction is left out.
  - x_i comes from planar kinematics (:func:`sagittal_positions`): the hip offset from the
    pelvis COM, the knee offset in the femur and the ankle offset in the tibia, each
    rotated by its segment's angle (pelvis -lean, thigh hip - lean, shank + knee). The
    offsets are those of the loaded model (:func:`model_geometry`). The foot COM is the
    ankle (H0914 talus mass_center 0 0 0). A knee translation that changes with the angle,
    as OpenSim's knee has, is not modelled.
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
Reused from :mod:`mjxgait.spinal.leg`: the leg geometry convention and segment lengths.
Not reused: reflex_gait's GH2010. That version has a smooth stance, output delays, the
theta_TO swing lean, rectified length terms and the k_phi knee reflex. SCONE's version
wins, as described above.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.core.errors import ConfigError
from mjxgait.core.params import Param, ParamSpec
from mjxgait.core.types import JOINTS_PER_LEG, MUSCLES_PER_LEG, Sensors
from mjxgait.spinal.controller import ControllerBase
from mjxgait.spinal.leg import SHANK_LENGTH, THIGH_LENGTH
from mjxgait.spinal.reflex import delay_buffer

SCONE_COMMIT = "02840feee25d4a243beb3977c35bb144e49b4f64"
CASE = "f0914m.GH2010v7.S10CW.D10"
PREFIX = "scone"

STATES: tuple[str, ...] = ("EarlyStance", "LateStance", "Liftoff", "Swing", "Landing")
UNKNOWN, EARLY, LATE, LIFTOFF, SWING, LANDING = -1, 0, 1, 2, 3, 4

#: Human0914.osim: hip_r location_in_parent (-0.0707 -0.0661) minus pelvis mass_center
#: (-0.0707 0) [m], (forward, up) in the pelvis frame; gait2d (H0918) has the same.
HIP_FROM_PELVIS_COM: tuple[float, float] = (0.0, -0.0661)
#: knee in the femur frame and ankle in the tibia frame (forward, up) [m]: gait2d's body
#: offsets (tibia_r 0 0 -0.396, calcn_r 0 0 -0.43); a loaded model gives its own
#: (:func:`model_geometry`).
KNEE_IN_FEMUR: tuple[float, float] = (0.0, -THIGH_LENGTH)
ANKLE_IN_TIBIA: tuple[float, float] = (0.0, -SHANK_LENGTH)

#: SCONE dof names (sided ones without the side) -> index in our joint order per leg.
DOF_JOINT: dict[str, int] = {"hip_flexion": JOINTS_PER_LEG.index("hip"),
                             "knee_angle": JOINTS_PER_LEG.index("knee"),
                             "ankle_angle": JOINTS_PER_LEG.index("ankle")}
MUSCLE_KEYS = ("KL", "L0", "KV", "V0", "KF", "F0", "C0")
MUSCLE_DEFAULTS = {"KL": 0.0, "L0": 1.0, "KV": 0.0, "V0": 0.0, "KF": 0.0, "F0": 0.0, "C0": 0.0}
COND_KEYS = ("pos_max", "pos_min")
COND_DEFAULTS = {"pos_max": 1e12, "pos_min": -1e12}           # ConditionalMuscleReflex.cpp:27-28
DOF_KEYS = ("P0", "KP", "V0", "KV", "C0")
DOF_DEFAULTS = {"P0": 0.0, "KP": 0.0, "V0": 0.0, "KV": 0.0, "C0": 0.0}


@dataclass(frozen=True)
class Reflex:
    """One ``Reflex { ... }`` block of a SCONE ReflexController inside a
    ConditionalController.

    kind: "MuscleReflex" | "ConditionalMuscleReflex" | "DofReflex"; states: the
    ConditionalController's ``states`` string; target: muscle without side; source: muscle
    (Muscle*) or dof (DofReflex), "" = the target, "_o" suffix = the other leg; delay [s];
    par: (key, SCONE value string) pairs, "~mean<lo,hi>" = free, a number = a constant;
    dof: the condition dof of a ConditionalMuscleReflex (without side).
    """

    kind: str
    states: str
    target: str
    source: str = ""
    delay: float = 0.0
    par: tuple[tuple[str, str], ...] = ()
    dof: str = ""

    @property
    def group(self) -> str:
        """The parameter prefix "S<mask>" of this reflex's ConditionalController."""
        return state_mask_name(self.states)

    @property
    def par_base(self) -> str:
        """GetParName: target, or target-source (Reflex.cpp:52-57)."""
        src = self.source or self.target
        return self.target if src == self.target else f"{self.target}-{src}"

    def key_name(self, key: str) -> str:
        """Full SCONE parameter name of ``key`` (condition bounds get "-<dof>")."""
        base = f"{self.par_base}-{self.dof}" if key in COND_KEYS else self.par_base
        return f"{self.group}.{base}.{key}"


def state_mask_name(states: str) -> str:
    """"S" + std::bitset<5>::to_string() of the named states (GaitStateController.cpp:79-95):
    bit k = STATES[k], printed from Landing down to EarlyStance."""
    bits = ["1" if s in states.split() else "0" for s in STATES]
    if "1" not in bits:
        raise ValueError(f"no gait state in {states!r}; known: {STATES}")
    return "S" + "".join(reversed(bits))


def parse_scone_value(text: str) -> tuple[float, float, float, bool]:
    """(mean, lower, upper, free) of a SCONE value: "~mean<lo,hi>" (also [..] or (..)) is a
    free parameter ([spot] par_info.cpp: "~" then the value as mean); a plain number is a
    constant, bounds [min(-1, v), max(1, v)] (for our ParamSpec only)."""
    s = text.strip()
    if not s.startswith("~"):
        v = float(s)
        return v, min(-1.0, v), max(1.0, v), False
    body = s[1:]
    lo, hi = -1e12, 1e12
    for o, c in (("<", ">"), ("[", "]"), ("(", ")")):
        if o in body:
            body, rng = body.split(o, 1)
            lo, hi = (float(x) for x in rng.rstrip(c).split(","))
    return float(body), lo, hi, True


# -- the case's config.scone, as data ----------------------------------------------------------
#: [C] Controller { type = GaitStateController stance_load_threshold = ~0.1<0.001,1>
#: leg_load_sensor_delay = 0 } (the thresholds not in [C] are SCONE's defaults, constants).
GAIT_STATE_PAR: tuple[tuple[str, str], ...] = (
    ("stance_load_threshold", "~0.1<0.001,1>"),
    ("landing_threshold", "0.0"),
    ("late_stance_threshold", "0.0"),
    ("liftoff_threshold", "-1.0"),
)
_ALL = "EarlyStance LateStance Liftoff Swing Landing"
_ST = "EarlyStance LateStance"
_SW = "Swing Landing"
_K = "<-10,10>"
#: [C] ConditionalControllers, in file order (tib_ant 20 ms, vasti 10 ms, hip 5 ms).
GH2010V7: tuple[Reflex, ...] = (
    Reflex("MuscleReflex", _ALL, "tib_ant", delay=0.020, par=(("KL", "~1.1" + _K), ("L0", "~0.71<0,2>"))),
    Reflex("MuscleReflex", _ALL, "tib_ant", "soleus", 0.020, (("KF", "~-0.3" + _K),)),
    Reflex("MuscleReflex", "EarlyStance LateStance Liftoff", "soleus", delay=0.020, par=(("KF", "~1.2" + _K),)),
    Reflex("MuscleReflex", "EarlyStance LateStance Liftoff", "gastroc", delay=0.020, par=(("KF", "~1.1" + _K),)),
    Reflex("ConditionalMuscleReflex", _ST, "vasti", delay=0.010, dof="knee_angle",
           par=(("KF", "~1.15" + _K), ("C0", "~0.09<-1,1>"), ("pos_max", "~-0.175<-1,0>"))),
    Reflex("DofReflex", _ST, "hamstrings", "pelvis_tilt", 0.005,
           (("KP", "~1.91" + _K), ("KV", "~0.25" + _K), ("P0", "-0.105"), ("C0", "~0.05<-1,1>"))),
    Reflex("DofReflex", _ST, "glut_max", "pelvis_tilt", 0.005,
           (("KP", "~1.91" + _K), ("KV", "~0.25" + _K), ("P0", "-0.105"), ("C0", "~0.05<-1,1>"))),
    Reflex("DofReflex", _ST, "iliopsoas", "pelvis_tilt", 0.005,
           (("KP", "~-1.91" + _K), ("KV", "~-0.25" + _K), ("P0", "-0.105"), ("C0", "~0.05<-1,1>"))),
    Reflex("MuscleReflex", "Liftoff", "iliopsoas", delay=0.005, par=(("C0", "~0.25<-1,1>"),)),
    Reflex("MuscleReflex", "Liftoff", "glut_max", delay=0.005, par=(("C0", "~-0.25<-1,1>"),)),
    Reflex("MuscleReflex", _SW, "iliopsoas", delay=0.005, par=(("KL", "~0.35" + _K), ("L0", "~0.6<0,2>"))),
    Reflex("DofReflex", _SW, "iliopsoas", "pelvis_tilt", 0.005,
           (("KP", "~1.15" + _K), ("KV", "~0.25" + _K), ("P0", "~-0.105<-1,1>"))),
    Reflex("MuscleReflex", _SW, "iliopsoas", "hamstrings", 0.005, (("KL", "~-4.0" + _K), ("L0", "~0.85<0,2>"))),
    Reflex("MuscleReflex", _SW, "hamstrings", delay=0.005, par=(("KF", "~0.65" + _K),)),
    Reflex("MuscleReflex", _SW, "glut_max", delay=0.005, par=(("KF", "~0.4" + _K),)),
)
#: the SCONE muscles the table names
SCONE_MUSCLES: tuple[str, ...] = ("hamstrings", "glut_max", "iliopsoas", "vasti", "gastroc", "soleus", "tib_ant")


def par_name(spec_name: str) -> str:
    """Our spec name -> SCONE .par name (strip ``scone.``)."""
    pre = PREFIX + "."
    if not spec_name.startswith(pre):
        raise ValueError(f"{spec_name!r} is not a {PREFIX}_gait parameter")
    return spec_name[len(pre):]


def spec_name(scone_name: str) -> str:
    """SCONE .par name -> our spec name (``scone.`` + the name)."""
    return f"{PREFIX}.{scone_name}"


def scone_gait_spec(reflexes: tuple[Reflex, ...] = GH2010V7,
                    gait_par: tuple[tuple[str, str], ...] = GAIT_STATE_PAR) -> ParamSpec:
    """Every parameter and constant the table names, ``scone.<SCONE name>``, in the order
    SCONE creates them (the .par order). Repeated names are one parameter, as in SCONE
    (par_io::get returns an existing name)."""
    rows: dict[str, Param] = {}

    def add(name: str, text: str, doc: str) -> None:
        v, lo, hi, free = parse_scone_value(text)
        n = spec_name(name)
        if n not in rows:
            rows[n] = Param(n, v, lo, hi, free, doc + ("" if free else " (constant in SCONE)"))

    for k, t in gait_par:
        add(k, t, f"GaitStateController.{k} [C]")
    for r in reflexes:
        keys = {"MuscleReflex": MUSCLE_KEYS, "ConditionalMuscleReflex": MUSCLE_KEYS + COND_KEYS,
                "DofReflex": DOF_KEYS}[r.kind]
        given = dict(r.par)
        bad = set(given) - set(keys)
        if bad:
            raise ValueError(f"{r.kind} {r.par_base}: unknown keys {sorted(bad)}")
        for k in keys:                          # SCONE's INIT_PAR order: the .par order
            if k in given:
                add(r.key_name(k), given[k], f"{r.kind} {r.par_base} {k} in {r.states} [C]")
    return ParamSpec(tuple(rows.values()))


# -- pure parts -----------------------------------------------------------------------------------
def sagittal_positions(sensors: Sensors, knee_in_femur: tuple[float, float] = KNEE_IN_FEMUR,
                       ankle_in_tibia: tuple[float, float] = ANKLE_IN_TIBIA,
                       hip_from_com: tuple[float, float] = HIP_FROM_PELVIS_COM) -> jax.Array:
    """(2,) [right, left] x(ankle) - x(pelvis COM) [m] (SCONE's ``sagittal_pos``, foot body =
    talus, COM at the ankle): the planar chain pelvis COM -> hip -> knee -> ankle, each
    offset (forward, up) in its segment's frame rotated by the segment's absolute angle
    a (counter-clockwise, x forward, z up; x-part dx cos a - dz sin a): pelvis -lean,
    thigh a_t = hip - lean, shank a_t + knee (the convention of :mod:`mjxgait.spinal.leg`)."""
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
    (default: same names); knee_in_femur, ankle_in_tibia, hip_from_com: joint offsets
    (forward, up) [m] in the femur, tibia and pelvis frames (the last from the pelvis COM),
    see :func:`sagittal_positions`; leg_length [m] (SCONE Leg::MeasureLength, the
    femur -> tibia -> talus origin distances; None = |knee_in_femur| + |ankle_in_tibia|).
    """

    reflexes: tuple[Reflex, ...] = GH2010V7
    spec: ParamSpec | None = None
    dt: float = 0.005
    delays: bool = True
    muscles: tuple[str, ...] = MUSCLES_PER_LEG
    muscle_map: tuple[tuple[str, str], ...] = ()
    knee_in_femur: tuple[float, float] = KNEE_IN_FEMUR
    ankle_in_tibia: tuple[float, float] = ANKLE_IN_TIBIA
    hip_from_com: tuple[float, float] = HIP_FROM_PELVIS_COM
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
def model_geometry(gm) -> dict:
    """knee_in_femur, ankle_in_tibia and hip_from_com (forward, up) [m] of a loaded
    GaitModel: the MuJoCo body offsets of tibia_r in femur_r, calcn_r (the ankle) in
    tibia_r, and femur_r in the pelvis minus the pelvis COM. Absent bodies keep the
    defaults."""
    import mujoco
    m, out = gm.mj_model, {}
    pos = {}
    for b in ("femur_r", "tibia_r", "calcn_r"):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)
        if i >= 0:
            pos[b] = np.asarray(m.body_pos[i], float)
    xz = lambda v: (float(v[0]), float(v[2]))                   # noqa: E731
    if "tibia_r" in pos:
        out["knee_in_femur"] = xz(pos["tibia_r"])
    if "calcn_r" in pos:
        out["ankle_in_tibia"] = xz(pos["calcn_r"])
    if "femur_r" in pos:
        out["hip_from_com"] = xz(pos["femur_r"] - np.asarray(gm.pelvis_ipos, float))
    return out


def make_from_options(opts: dict, dt: float, gm=None) -> SconeGaitController:
    """Controller from ``controller.options``: ``delays`` (bool, default true), ``muscles``
    (our muscle names per leg in the body's order, default MUSCLES_PER_LEG), ``muscle_map``
    ({SCONE name: our name}, default the same names). Geometry from ``gm`` when given.
    Bad options -> ConfigError."""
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
    geo = model_geometry(gm) if gm is not None else {}
    try:
        return SconeGaitController(dt=dt, delays=delays, muscles=tuple(muscles),
                                   muscle_map=tuple(sorted(mmap.items())), **geo)
    except ValueError as e:
        raise ConfigError(f"controller.options: {e}") from None


def from_config(opts: dict, ctx) -> SconeGaitController:
    """Registry factory (``controller.arch = "scone_gait"``), see :func:`make_from_options`."""
    return make_from_options(opts, ctx.dt, ctx.gm)


__all__ = ["GH2010V7", "Reflex", "SconeGaitController", "SconeGaitState", "scone_gait_spec",
           "update_leg_states", "sagittal_positions", "par_name", "spec_name", "parse_scone_value",
           "state_mask_name", "from_config", "make_from_options", "STATES"]
