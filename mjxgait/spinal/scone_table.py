"""SCONE's regression case ``f0914m.GH2010v7.S10CW.D10`` as data for
:mod:`mjxgait.spinal.scone_gait`: its reflexes (:class:`Reflex`, :data:`GH2010V7`), the
gait-state thresholds, SCONE's parameter names and values, and the ParamSpec they make.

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

Parameter names (Reflex.cpp:46-57 GetParName, MuscleReflex.cpp:27-28, DofReflex.cpp:28-29,
ConditionalMuscleReflex.cpp:26; [spot] spot/par_io.cpp:30-41, spot/par_tools.h:7-23):
  "S<mask>." + target ["-" + source] + "." + key. The condition bound is named
  "S<mask>." + target ["-" + source] + "-" + dof + ".pos_max".
  Only a value written ``~mean<lo,hi>`` is an optimised parameter. A plain number such as
  ``P0 = -0.105`` in stance, or the delays, is a constant ([spot] par_io.cpp:38-40). A key
  the config does not give keeps its default and is no parameter (par_tools.h:22).

The spec (:func:`scone_gait_spec`) is ``scone.`` + the SCONE name, one to one
(:func:`par_name`). It has SCONE's 29 free parameters of [C], the 29 controller lines of 2846_0.518_0.517.par, plus 6
constants as fixed entries: the three stance P0 = -0.105 and the three sagittal thresholds.
The seven ``<dof>.offset`` lines of a .par belong to the initial state
(ModelOpenSim3.cpp:204-216), not to this controller (:mod:`mjxgait.core.par_file`).
"""
from __future__ import annotations

from dataclasses import dataclass

from mjxgait.core.params import Param, ParamSpec
from mjxgait.spinal.scone_states import STATES

SCONE_COMMIT = "02840feee25d4a243beb3977c35bb144e49b4f64"
CASE = "f0914m.GH2010v7.S10CW.D10"
PREFIX = "scone"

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
