"""Spinal network architectures as data (thesis ch. 5) and the controller that runs them.

Architectures (``make_controller(arch, dt=..., mlr=...)``):
  single_joint  §5.1: one hip CPG (Eq. 2.7, output V, §5.1 constants but sigma_f/W_o of
                §2.3.2, see below), iliopsoas/glut_max, joint-angle SNs inhibiting the
                MNs. Only the right leg is driven; left-leg muscles get 0 (the thesis
                model had one joint).
  joint6        §5.2, Fig. 5.6: hip, knee, ankle CPG per leg (Eq. 2.8). Knee PF fed by the
                hip flexor SN Ia (+ to F, - to E); ankle PF by toe (F) / heel (E) ground SNs
                and fall SNs (FB -> F, FF -> E). Hamstrings and rect_fem are not driven
                (the thesis excluded the biarticular HAM and RF in §5.2). Defaults: Table A.1.
  muscle8       §5.3, Figs. 5.10-5.11, 5.15: Hip1, Hip2, Knee, Ankle per leg with SH1
                (Hip1 flexor Ia -> Hip2 flexor PF) and SH2 (Hip2 flexor Ia -> Knee PF F +,
                E -, and Ankle PF F +); W_c couples the two Hip1 flexor RGs. Defaults: Table B.1.
  phase4        §5.4, Figs. 5.25-5.26: HK and KA per leg, SHK (HK flexor Ia -> KA PF F +,
                E -), W_c between the HK flexors, per-muscle weights of Table B.2 mapped
                onto our muscles (:data:`TABLE_B2_MAP`); with the reflex balance controller
                of :mod:`mjxgait.spinal.reflex` combined as u = max(u_CPG, sens_sens * u_reflex).

Every CPG and every parameter is shared by both legs; the left leg starts in anti-phase
(its initial RG state is the right one negated, i.e. left F = right E). Exteroceptor
routing (all walking architectures): GF (toe) -> flexor PF, GB (heel) -> extensor PF
(§5.2: "SNG of toe ... flexor PF, heel SNG ... extensor PF"), FB -> flexor PF, FF ->
extensor PF (§3.4.2.5). Trunk angle is forward-positive here (types.py), so FF = SN(phi),
FB = SN(-phi), phi = trunk_angle + 0.03 * trunk_angvel.

Free parameters (defaults): single_joint 15, joint6 79, muscle8 84, phase4 54 network + 36
reflex = 90.

Thesis ambiguities and our choices:
  * single_joint RG: sigma_f = 3, W_o = 0.2 (the Eq. 2.7 constants of §2.3.2) instead of the
    sigma_f = 30, W_o = 0.1 printed in §5.1: only the former reproduce §5.1's own Eq. 5.1
    (measurements: docs/design-notes.md). tau_m, tau_s, A_f, eps, sigma_s are §5.1's.
  * ``i_inj P`` (Table B.1/B.2) = phase [rad] of each CPG's injected sine (the values
    0.975 ... 5.71 lie in [0, 2 pi); "RG neurons have the same initial frequency, but
    different initial phase", §5.3); the left leg adds pi. i_inj is off unless the MLR sets it.
  * ``Wm`` (Tables A.1, B.1) = W_RG->PF of Eq. 2.10 (the only RG->PF weight the tables lack);
    ``Wpf``/``Wpe`` = PF->MN weights of the flexor/extensor side.
  * RG initial state: the tables give V, y of one half-centre; we take it as the right
    flexor, the right extensor is its negation (§2.3.2 init y_F = -y_E), the left leg the
    negation of the right (anti-phase).
  * W_c: Table B.1 sets W_c = 0 (legs uncoupled, phase only from the initial state); we use
    the §2.3.2 value 0.16 so that the legs are actively held in anti-phase.
  * Table B.1 ``Wcii`` (ankle) and Table A.1 ``Wsiar``/``Weii`` are not defined in the text:
    not implemented. Ib/II afferents are in the CPG only for joint6 (Fig. 2.2 scheme); in
    muscle8/phase4 they belong to the reflex controller (§2.3.1 "final CPG arrangement
    contains only sensors of type Ia").
  * SN units: SNF values (rad) are kept; SNG values are in N in the tables, ours are in body
    weights (alpha 20, theta0 0.05); SN Ia/Ib/II values of Table A.1 are GAIT2DE units and
    replaced by ours (l_opt/s, F_max, l_opt).
  * Sign of the extensor side: PF/MN weights are all >= 0; inhibitory links (SH2 -> knee E,
    SHK -> KA E, Ib -> opposite MN, angle SN -> own MN) carry sign -1 as data.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from mjxgait.core.errors import ConfigError
from mjxgait.spinal.controller import ControllerBase, rhythm_signal_of_rg
from mjxgait.spinal.cpg import CPGDef, Link, cpg_layers, cpg_param_entries, cpg_sensory
from mjxgait.spinal.mlr import MLRConfig
from mjxgait.spinal.neurons import (RGParams, RGState, eq51_frequency, exteroceptors, rg_deriv,
                                    rg_vdp_deriv, rk4)
from mjxgait.core.params import Param, ParamSpec
from mjxgait.core.types import MUSCLES_PER_LEG, N_MUSCLES, Sensors

K_DT = 0.03          # §3.4.2.5 derivative gain of the vestibular signal [s]
_MIDX = {m: i for i, m in enumerate(MUSCLES_PER_LEG)}

# -- muscle groups (thesis -> ours), kept as data ------------------------------------------
#: thesis muscle-targeted groups (§5.3.2) -> our muscles (flexor, extensor)
GROUPS_8CPG = {"hip1": (("iliopsoas",), ("glut_max",)),
               "hip2": (("rect_fem",), ("hamstrings",)),
               "knee": (("gastroc", "bifemsh"), ("vasti",)),
               "ankle": (("tib_ant",), ("soleus",))}
#: Table B.2 (OpenSim, 4-CPG) muscles lumped into each of our muscles; our weight default
#: is the mean of theirs (a muscle of ours stands for the listed group).
TABLE_B2 = {"addmaglsch": 0.05, "bflh": 0.22, "bfsh": 0.4, "edl": 0.43, "ehl": 0.16,
            "fdl": 0.024, "fhl": 0.074, "gaslat": 0.19, "gasmed": 0.37, "glmax1": 0.2,
            "glmax2": 0.25, "glmax3": 0.047, "grac": 0.23, "iliacus": 0.85, "perbrev": 0.02,
            "perlong": 0.049, "psoas": 0.58, "recfem": 0.29, "sart": 0.31, "semimem": 0.35,
            "semiten": 0.31, "soleus": 0.46, "tfl": 0.45, "tibant": 0.79, "tibpost": 0.075,
            "vasint": 0.064, "vaslat": 0.15, "vasmed": 0.096}
TABLE_B2_MAP = {"iliopsoas": ("iliacus", "psoas"), "rect_fem": ("recfem",),
                "bifemsh": ("bfsh",), "glut_max": ("glmax1", "glmax2", "glmax3"),
                "hamstrings": ("bflh", "semimem", "semiten"),
                "vasti": ("vasint", "vaslat", "vasmed"), "tib_ant": ("tibant",),
                "gastroc": ("gaslat", "gasmed"), "soleus": ("soleus",)}
#: muscles of Table B.2 with no counterpart among our 9 (dropped): grac, sart, addmaglsch,
#: tfl, edl, ehl, fdl, fhl, perbrev, perlong, tibpost.


def b2_weight(m: str) -> float:
    return float(np.mean([TABLE_B2[k] for k in TABLE_B2_MAP[m]]))


def _ext(ff=None, fb=None, gf=None, gb=None):
    """PF links for exteroceptors: returns (flexor links, extensor links)."""
    F, E = [], []
    if fb: F.append(Link("FB", fb))
    if gf: F.append(Link("GF", gf))
    if ff: E.append(Link("FF", ff))
    if gb: E.append(Link("GB", gb))
    return F, E


def _arch_muscle8():
    g = GROUPS_8CPG
    h1f, h1e = _ext("pf.w_ff", "pf.w_fb", "pf.w_gf", "pf.w_gb")
    h2f, h2e = _ext(gf="pf.w_gf", gb="pf.w_gb")
    anf, ane = _ext("pf.w_ff", "pf.w_fb", "pf.w_gf", "pf.w_gb")
    d = lambda **kw: tuple(kw.items())
    cpgs = (
        CPGDef("hip1", *g["hip1"], tuple(h1f), tuple(h1e), ("ia",), contra=True, defaults=d(**{
            "rg.V0": 1, "rg.y0": 3, "rg.i_inj_phase": 0.975, "pf.alpha": 25.75, "pf.theta": 0.8179,
            "pf.w_fb": 5.246, "pf.w_ff": 11.17, "pf.w_gb": 0.8187, "pf.w_gf": 2.834,
            "mn.alpha": 9.669, "mn.theta": 5.012, "mn.w_pf": 44.01, "mn.w_pe": 9.698,
            "mn.w_ia": 0.2337, "pf.w_rg": 1.187})),
        CPGDef("hip2", *g["hip2"], tuple(h2f) + (Link("ia:hip1:F", "pf.w_sh1"),), tuple(h2e),
               ("ia",), defaults=d(**{
            "rg.V0": 1, "rg.y0": -1, "rg.i_inj_phase": 1.67, "pf.alpha": 35.05, "pf.theta": 1.753,
            "pf.w_gb": 23.37, "pf.w_gf": 6.566, "pf.w_sh1": 1.865,
            "mn.alpha": 9.971, "mn.theta": 0.8913, "mn.w_pf": 51.49, "mn.w_pe": 1.813,
            "mn.w_ia": 0.04789, "pf.w_rg": 0.8374})),
        CPGDef("knee", *g["knee"], (Link("ia:hip2:F", "pf.w_sh2kf"),),
               (Link("ia:hip2:F", "pf.w_sh2ke", -1.0),), ("ia",), defaults=d(**{
            "rg.V0": 0.5, "rg.y0": 0, "rg.i_inj_phase": 1.69, "pf.alpha": 11.15, "pf.theta": 0.9901,
            "pf.w_sh2kf": 4.229, "pf.w_sh2ke": 2.495,
            "mn.alpha": 9.087, "mn.theta": 1.096, "mn.w_pf": 4.894, "mn.w_pe": 1.765,
            "mn.w_ia": 0.4414, "pf.w_rg": 0.2037})),
        CPGDef("ankle", *g["ankle"], tuple(anf) + (Link("ia:hip2:F", "pf.w_sh2a"),), tuple(ane),
               ("ia",), defaults=d(**{
            "rg.V0": -0.5, "rg.y0": 2, "rg.i_inj_phase": 5.71, "pf.alpha": 35.62, "pf.theta": 0.8348,
            "pf.w_fb": 1.121, "pf.w_ff": 2.006, "pf.w_gb": 2.108, "pf.w_gf": 3.23, "pf.w_sh2a": 0.9171,
            "mn.alpha": 8.935, "mn.theta": 2.977, "mn.w_pf": 6.175, "mn.w_pe": 7.428,
            "mn.w_ia": 13.6, "pf.w_rg": 0.1347})),
    )
    # Table B.1 common; W_c = 0.16 from §2.3.2 (Table B.1 has 0, but then nothing couples
    # the legs); sigma_f = 2, A_f = 1, eps = 2, sigma_s = 20 (0.63 Hz).
    common = dict(tau_m=0.35, tau_s=3.5, sigma_f=2.0, A_f=1.0, eps=2.0, sigma_s=20.0, W_i=0.1,
                  W_c=0.16, snf_alpha=600.0, snf_theta0=0.025)
    return cpgs, common, {m: 1.0 for m in MUSCLES_PER_LEG}


def _arch_joint6():
    anf, ane = _ext("pf.w_ff", "pf.w_fb", "pf.w_gf", "pf.w_gb")
    aff = ("ia", "ib", "ii")
    d = lambda **kw: tuple(kw.items())
    # Table A.1 (GAIT2DE 8-CPG; the 6-CPG values are not tabulated): Hip1 -> hip, Knee -> knee,
    # Ankle -> ankle. SN Ia/Ib/II slopes/onsets of A.1 are in GAIT2DE units, not used.
    mn_a1 = lambda a, t, wpf, wpe, wia, wib, wii, wm: {
        "mn.alpha": a, "mn.theta": t, "mn.w_pf": wpf, "mn.w_pe": wpe, "mn.w_ia": wia,
        "mn.w_ib": wib, "mn.w_ii": wii, "pf.w_rg": wm}
    cpgs = (
        CPGDef("hip", ("iliopsoas",), ("glut_max",), (), (), aff, contra=True,
               defaults=d(**{"rg.V0": 0.0, "rg.y0": 4.24, "pf.alpha": 11.9, "pf.theta": 0.0,
                             **mn_a1(9.31, 3.14, 22.6, 41.4, 15.4, 6.78, 0.617, 0.469)})),
        CPGDef("knee", ("bifemsh", "gastroc"), ("vasti",), (Link("ia:hip:F", "pf.w_sh_kf"),),
               (Link("ia:hip:F", "pf.w_sh_ke", -1.0),), aff,
               defaults=d(**{"rg.V0": 0.0, "rg.y0": 8.16, "pf.alpha": 16.6, "pf.theta": 0.0,
                             **mn_a1(18.9, 4.6, 27.5, 22.1, 11.7, 6.16, 0.25, 0.724)})),
        CPGDef("ankle", ("tib_ant",), ("soleus",), tuple(anf), tuple(ane), aff,
               defaults=d(**{"rg.V0": 0.0, "rg.y0": 4.0, "pf.alpha": 13.9, "pf.theta": 0.0,
                             "pf.w_gb": 1.08, "pf.w_gf": 1.25,
                             **mn_a1(13.3, 5.25, 24.5, 36.2, 13.6, 7.02, 0.51, 0.296)})),
    )
    # §2.3.2 / Table A.1 common constants
    common = dict(tau_m=0.35, tau_s=3.5, sigma_f=3.0, A_f=1.54, eps=0.821, sigma_s=50.0,
                  W_i=0.124, W_c=0.16, snf_alpha=2.65, snf_theta0=0.297)
    weights = {m: (0.0 if m in ("hamstrings", "rect_fem") else 1.0) for m in MUSCLES_PER_LEG}
    return cpgs, common, weights


def _arch_phase4():
    f, e = _ext("pf.w_ff", "pf.w_fb", "pf.w_gf", "pf.w_gb")
    d = lambda **kw: tuple(kw.items())
    # Table B.2 gives MN theta = 0, but with I = (2 PF + 0.2 Ia) / 2 >= 0 that keeps MN >= 0.5
    # even when theta_MLR clamps PF to 0, contradicting Fig. 5.28 (no output while clamped);
    # we use MN theta = 0.5 so that a clamped PF gives MN ~ 0 (HK 2.5e-3, KA 3e-7).
    mnb2 = {"mn.w_pf": 2.0, "mn.w_pe": 2.0, "mn.w_ia": 0.2, "sn_ia.alpha": 200.0,
            "sn_ia.theta0": 0.2, "pf.theta": 0.0, "mn.theta": 0.5}
    cpgs = (
        CPGDef("hk", ("iliopsoas", "rect_fem", "bifemsh"), ("glut_max", "hamstrings", "vasti"),
               tuple(f), tuple(e), ("ia",), contra=True, defaults=d(**{
                   "rg.V0": 1, "rg.y0": 0, "rg.i_inj_phase": 0.975, "pf.alpha": 13.085,
                   "pf.w_fb": 0.64512, "pf.w_ff": 0.38063, "pf.w_gb": 0.20724, "pf.w_gf": 0.99489,
                   "mn.alpha": 12.0, **mnb2})),
        CPGDef("ka", ("tib_ant",), ("soleus", "gastroc"),
               tuple(f) + (Link("ia:hk:F", "pf.w_shkf"),), tuple(e) + (Link("ia:hk:F", "pf.w_shke", -1.0),),
               ("ia",), defaults=d(**{
                   "rg.V0": 0, "rg.y0": 3, "rg.i_inj_phase": 5.71, "pf.alpha": 15.0,
                   "pf.w_fb": 0.47609, "pf.w_ff": 0.77329, "pf.w_gb": 0.89878, "pf.w_gf": 0.83047,
                   "pf.w_shkf": 0.49658, "pf.w_shke": 0.91930, "mn.alpha": 30.0, **mnb2})),
    )
    # SN Ia onset 0.2 and alpha 200 of Table B.2 are kept (units: l_opt/s here).
    common = dict(tau_m=0.35, tau_s=3.5, sigma_f=2.0, A_f=1.0, eps=2.0, sigma_s=20.0, W_i=0.1,
                  W_c=0.16, snf_alpha=51.184, snf_theta0=-0.025556)
    return cpgs, common, {m: b2_weight(m) for m in MUSCLES_PER_LEG}


def _arch_single_joint():
    cpgs = (CPGDef("hip", ("iliopsoas",), ("glut_max",), (), (), ("angle",), joint="hip",
                   defaults=(("rg.V0", 1.0), ("rg.y0", 6.0), ("pf.w_rg", 1.0), ("pf.alpha", 5.0),
                             ("pf.theta", 0.0), ("mn.alpha", 20.0), ("mn.theta", 0.25),
                             ("mn.w_pf", 1.0), ("mn.w_pe", 1.0), ("mn.w_angle", 1.0),
                             ("sn_angle.alpha", 20.0), ("sn_angle.theta0", 0.2))),)
    # §5.1: eps 0.1, tau_m 0.5, tau_s 10, A_f 1, sigma_s 75 (0.6 Hz). sigma_f and W_o: the
    # Eq. 2.7 constants of §2.3.2 (sigma_f 3, W_o 0.2), not §5.1's printed 30 / 0.1: only they
    # reproduce Eq. 5.1 (docs/design-notes.md, "Frequency law").
    common = dict(tau_m=0.5, tau_s=10.0, sigma_f=3.0, A_f=1.0, eps=0.1, sigma_s=75.0, W_o=0.2)
    return cpgs, common, {m: (1.0 if m in ("iliopsoas", "glut_max") else 0.0) for m in MUSCLES_PER_LEG}


ARCHS = {"single_joint": _arch_single_joint, "joint6": _arch_joint6,
         "muscle8": _arch_muscle8, "phase4": _arch_phase4}


def _common_entries(c: dict, rg_model: str) -> list[Param]:
    """Shared RG constants and exteroceptor SNs (names ``rg.*``, ``snf.*``, ``sng.*``)."""
    P = lambda n, d, lo, hi, free, doc: Param(n, float(d), lo, hi, free, doc)
    walk = rg_model == "eq2.8"
    sf_hi = 6.0 if walk else 40.0     # sigma_f/A_f set the stiffness; these keep RK4 at 5 ms stable
    out = [P("rg.tau_m", c["tau_m"], 0.2, 1.0, False, "membrane time constant [s]"),
           P("rg.tau_s", c["tau_s"], 1.0, 20.0, False, "slow current time constant [s]"),
           P("rg.sigma_f", c["sigma_f"], 1.2, sf_hi, walk, "current-voltage shape"),
           P("rg.A_f", c["A_f"], 0.3, 5.0, walk, "initial amplitude parameter A_f"),
           P("rg.eps", c["eps"], 0.0, 5.0, False, "initial i_inj gain epsilon"),
           P("rg.sigma_s", c["sigma_s"], 5.0, 250.0, True,
             "frequency gain sigma_s (replaced by an MLR sigma_s schedule when given)")]
    if rg_model == "eq2.7":
        return out + [P("rg.W_o", c["W_o"], 0.0, 1.0, False, "Eq. 2.7 half-centre inhibition")]
    return out + [
        P("rg.W_i", c["W_i"], 0.0, 1.0, True, "half-centre inhibition (Eq. 2.8)"),
        P("rg.W_c", c["W_c"], 0.0, 1.0, True, "contralateral flexor inhibition (Eq. 2.8)"),
        P("rg.rho_i", 0.1, 0.01, 5.0, False, "gate slope of W_i"),
        P("rg.rho_c", 0.1, 0.01, 5.0, False, "gate slope of W_c"),
        P("rg.mu", 1e-6, 0.0, 1e-3, False, "amplitude learning step"),
        P("rg.nu", 20.0, 1.0, 50.0, False, "amplitude learning scale"),
        P("rg.lam", 1.0, 0.0, 5.0, False, "epsilon adaptation step"),
        P("rg.xi", 1.0, 0.0, 5.0, False, "epsilon adaptation gain"),
        # SNF: Table A.1/B.1/B.2 values (rad); SNG: ours, GRF in body weights (the tables use N)
        P("snf.alpha", c["snf_alpha"], 1.0, 1000.0, True, "fall SN slope [1/rad]"),
        P("snf.theta0", c["snf_theta0"], -0.2, 0.5, True, "fall SN onset [rad]"),
        P("sng.alpha", 20.0, 1.0, 100.0, True, "ground SN slope [1/BW]"),
        P("sng.theta0", 0.05, 0.0, 1.0, True, "ground SN onset [BW]")]


def build_spec(arch: str, reflex_prefix: str | None = None):
    """(cpgs, rg_model, ParamSpec) of an architecture (plus the reflex spec if asked)."""
    cpgs, common, weights = ARCHS[arch]()
    rg_model = "eq2.7" if arch == "single_joint" else "eq2.8"
    entries = _common_entries(common, rg_model)
    fixed_sj = ("rg.i_inj_phase",) if arch == "single_joint" else ()
    for c in cpgs:
        entries += cpg_param_entries(c, fixed=fixed_sj)
    driven = {m for c in cpgs for m in c.flexors + c.extensors}
    for m in MUSCLES_PER_LEG:
        w = weights[m] if m in driven else 0.0
        entries.append(Param(f"muscle.{m}.w", w, 0.0, 2.0, m in driven and w > 0,
                             "MN -> muscle excitation weight"))
    spec = ParamSpec(tuple(entries))
    if reflex_prefix:
        from mjxgait.spinal.reflex import reflex_spec
        spec = spec + reflex_spec(reflex_prefix)
    return cpgs, rg_model, spec


@dataclass(frozen=True)
class SpinalController(ControllerBase):
    """:class:`~mjxgait.core.controller.Controller` of a CPG network (+ optional reflexes).

    State: ``{"rg": RGState with fields (2 legs, n_cpg, 2), "reflex": ReflexState | ()}``.
    aux: ``rg``, ``pf``, ``mn`` (2, n_cpg, 2) [leg, cpg (order of ``cpg_names``), (F, E)],
    ``sigma_s`` (), ``theta_mlr`` (), ``u_cpg`` (18,).
    """

    arch: str
    spec: ParamSpec
    dt: float
    mlr: MLRConfig
    cpgs: tuple[CPGDef, ...]
    rg_model: str = "eq2.8"
    coupling: str = "gated_v"
    learn: bool = True
    right_only: bool = False
    reflex_prefix: str | None = None
    reflex_delays: tuple[tuple[str, float], ...] | None = None

    @property
    def cpg_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cpgs)

    # descriptive hooks (core.controller)
    @property
    def signal_names(self) -> tuple[str, ...]:
        return self.cpg_names

    def rhythm_signal(self, aux: dict):
        return rhythm_signal_of_rg(aux)

    def rhythm_law(self, sigma_s: float) -> float | None:
        """Eq. 5.1 for the Eq. 2.7 RG (single_joint), else None."""
        return eq51_frequency(sigma_s) if self.rg_model == "eq2.7" else None

    def _g(self, p):
        return self.spec.view(p).__getitem__

    def _reflex_ticks(self):
        from mjxgait.spinal.reflex import delay_ticks
        return delay_ticks(self.dt, dict(self.reflex_delays) if self.reflex_delays else None)

    def _reflex_p(self, p):
        """The reflex vector (len(reflex.PARAM_KEYS),) in PARAM_KEYS order, read by name."""
        from mjxgait.spinal.reflex import PARAM_KEYS
        return self.spec.view(p).vector([f"{self.reflex_prefix}.{k}" for k in PARAM_KEYS])

    def init(self, p):
        g = self._g(p)
        V0 = jnp.stack([g(f"{c}.rg.V0") for c in self.cpg_names])
        y0 = jnp.stack([g(f"{c}.rg.y0") for c in self.cpg_names])
        Vr, yr = jnp.stack([V0, -V0], -1), jnp.stack([y0, -y0], -1)     # E mirrors F
        V, y = jnp.stack([Vr, -Vr]), jnp.stack([yr, -yr])                # left = anti-phase
        ones = jnp.ones_like(V)
        rg = RGState(V, y, jnp.zeros_like(V), g("rg.A_f") * ones, g("rg.eps") * ones)
        st = {"rg": rg, "reflex": ()}
        if self.reflex_prefix:
            from mjxgait.spinal.reflex import reflex_init
            st["reflex"] = reflex_init(self._reflex_p(p), self._reflex_ticks())
        return st

    def _rg_params(self, g):
        n = len(self.cpgs)
        get = lambda k, d=0.0: g(f"rg.{k}") if f"rg.{k}" in self.spec else jnp.float32(d)
        wc = jnp.stack([get("W_c") if c.contra else jnp.float32(0.0) for c in self.cpgs])
        full = lambda v: jnp.broadcast_to(v, (2, n))
        return RGParams(tau_m=full(get("tau_m")), tau_s=full(get("tau_s")),
                        sigma_f=full(get("sigma_f")), W_o=full(get("W_o")), W_i=full(get("W_i")),
                        W_c=full(wc), rho_i=full(get("rho_i", 0.1)), rho_c=full(get("rho_c", 0.1)),
                        mu=full(get("mu")), nu=full(get("nu", 20.0)), lam=full(get("lam")),
                        xi=full(get("xi", 1.0)))

    def step(self, p, state, sensors: Sensors, t):
        g = self._g(p)
        sig = self.mlr(t)
        sigma_s = g("rg.sigma_s") if sig.sigma_s is None else sig.sigma_s
        n = len(self.cpgs)
        sigma_s = jnp.broadcast_to(sigma_s, (2, n))
        rp = self._rg_params(g)
        phase = jnp.stack([g(f"{c}.rg.i_inj_phase") for c in self.cpg_names])
        phase = jnp.stack([phase, phase + jnp.pi])                      # (2, n), left + pi
        w_inj = 2.0 * jnp.pi * self.mlr.f_inj

        def deriv(s, tt):
            i_inj = self.mlr.i_inj(tt) * jnp.sin(w_inj * tt + phase)
            if self.rg_model == "eq2.7":
                return rg_vdp_deriv(s, rp, sigma_s, i_inj, learn=self.learn)
            return rg_deriv(s, rp, sigma_s, i_inj, s.y[::-1, :, 0], s.V[::-1, :, 0],
                            learn=self.learn, coupling=self.coupling)

        rg = rk4(deriv, state["rg"], t, self.dt)
        rg_out = rg.V if self.rg_model == "eq2.7" else rg.y               # (2, n, 2)

        # exteroceptors (2,) per leg
        ext = {}
        if "snf.alpha" in self.spec:
            ext = exteroceptors(sensors, g("snf.alpha"), g("snf.theta0"), g("sng.alpha"),
                                g("sng.theta0"), K_DT)
            ext["FF"], ext["FB"] = (jnp.broadcast_to(ext[k], (2,)) for k in ("FF", "FB"))
        own = {}
        for c in self.cpgs:
            own[c.name] = cpg_sensory(c, g, _MIDX, sensors)
            for side in ("F", "E"):
                if f"ia_{side}" in own[c.name]:
                    ext[f"ia:{c.name}:{side}"] = own[c.name][f"ia_{side}"]
        pfs, mns = [], []
        for k, c in enumerate(self.cpgs):
            pf_k, mn_k = cpg_layers(c, g, rg_out[:, k], ext, own[c.name], sig.alpha_mlr, sig.theta_mlr)
            pfs.append(pf_k); mns.append(mn_k)
        pf_all, mn_all = jnp.stack(pfs, 1), jnp.stack(mns, 1)            # (2, n, 2)

        u = jnp.zeros((2, len(MUSCLES_PER_LEG)), jnp.float32)
        for k, c in enumerate(self.cpgs):
            for side, muscles in enumerate((c.flexors, c.extensors)):
                for m in muscles:
                    val = jnp.clip(g(f"muscle.{m}.w") * mn_all[:, k, side], 0.0, 1.0)
                    u = u.at[:, _MIDX[m]].max(val)
        if self.right_only:
            u = u.at[1].set(0.0)
        u = u.reshape(N_MUSCLES)
        u_cpg = u
        rstate = state["reflex"]
        if self.reflex_prefix:
            from mjxgait.spinal.reflex import reflex_excitation
            rstate, u_ref, _ = reflex_excitation(self._reflex_p(p), rstate, sensors, None,
                                                 self._reflex_ticks())
            u = jnp.maximum(u, sig.sens_sens * u_ref)                     # §5.5
        aux = {"rg": rg_out, "pf": pf_all, "mn": mn_all, "sigma_s": sigma_s[0, 0],
               "theta_mlr": jnp.asarray(sig.theta_mlr, jnp.float32), "u_cpg": u_cpg}
        return {"rg": rg, "reflex": rstate}, u, aux


def make_controller(arch: str, *, dt: float = 0.005, mlr: MLRConfig | None = None,
                    reflex: bool | None = None, coupling: str = "gated_v", learn: bool = True,
                    reflex_delays: Any = "default", sigma_s: float | None = None) -> SpinalController:
    """Build a spinal-network controller.

    arch: "single_joint" | "joint6" | "muscle8" | "phase4" ("openloop" lives in
      :mod:`mjxgait.spinal.openloop`). mlr: upper-controller schedules (default: constants).
    reflex: add the reflex balance controller (u = max(u_CPG, sens_sens u_reflex)); default
      True for phase4 (§5.4), False otherwise. Its parameters are appended as ``reflex.*``.
    coupling: RG half-centre coupling form, see :mod:`mjxgait.spinal.neurons`.
    learn: integrate the learning rules (Hebbian sigma_s, A_f, eps); they only act when
      i_inj != 0 (A_f also drifts at mu = 1e-6, negligibly).
    sigma_s: constant sigma_s for every CPG (overrides the MLR schedule; config ``mlr.sigma_s``).
    """
    if arch not in ARCHS:
        raise ValueError(f"unknown architecture {arch!r}; known: {sorted(ARCHS)} (openloop: mjxgait.spinal.openloop)")
    mlr = mlr or MLRConfig()
    if sigma_s is not None:
        mlr = mlr.with_sigma_s(sigma_s)
    if reflex is None:
        reflex = arch == "phase4"
    if reflex and arch == "single_joint":
        raise ValueError("single_joint has no reflex controller")
    cpgs, rg_model, spec = build_spec(arch, "reflex" if reflex else None)
    if reflex_delays == "default":
        from mjxgait.spinal.reflex import DEFAULT_DELAYS
        reflex_delays = tuple(DEFAULT_DELAYS.items())
    return SpinalController(arch, spec, float(dt), mlr, cpgs, rg_model, coupling, learn,
                            right_only=arch == "single_joint",
                            reflex_prefix="reflex" if reflex else None,
                            reflex_delays=reflex_delays if reflex else None)


def from_config(arch: str, opts: dict, ctx) -> SpinalController:
    """Registry factory of the network ``arch`` (a key of :data:`ARCHS`): the MLR table and
    ``mlr.sigma_s`` of ``ctx``, ``controller.options`` as keywords of :func:`make_controller`."""
    mlr = ctx.mlr()
    try:
        return make_controller(arch, dt=ctx.dt, mlr=mlr, sigma_s=ctx.sigma_s, **opts)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"controller.options for {arch}: {e}") from None
