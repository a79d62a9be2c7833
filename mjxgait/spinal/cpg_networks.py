"""The four CPG network architectures of thesis ch. 5 as data (:class:`NetworkDef`), run by
:class:`mjxgait.spinal.network.SpinalController`; the registry names them
(:data:`mjxgait.spinal.registry.REGISTRY`, ``controller.arch``).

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
                onto our muscles (:data:`TABLE_B2_MAP`). The registry's ``phase4`` adds the
                reflex balance controller of :mod:`mjxgait.spinal.reflex`, merged as
                u = max(u_CPG, sens_sens * u_reflex) (:mod:`mjxgait.spinal.hybrid`).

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

import numpy as np

from mjxgait.core.types import MUSCLES_PER_LEG
from mjxgait.spinal.cpg import CPGDef, Link


@dataclass(frozen=True)
class NetworkDef:
    """One architecture: name (``controller.arch``); cpgs: the CPG types (shared by both
    legs); common: shared RG constants and fall-SN values (keys ``tau_m``, ``tau_s``,
    ``sigma_f``, ``A_f``, ``eps``, ``sigma_s`` and ``W_o`` (Eq. 2.7) or ``W_i``, ``W_c``,
    ``snf_alpha``, ``snf_theta0`` (Eq. 2.8)); weights: MN -> muscle weight default per muscle
    of MUSCLES_PER_LEG; rg_model: "eq2.7" | "eq2.8"; right_only: the left leg gets 0; fixed:
    CPG parameter names (below the CPG prefix) not free."""

    name: str
    cpgs: tuple[CPGDef, ...]
    common: dict
    weights: dict
    rg_model: str = "eq2.8"
    right_only: bool = False
    fixed: tuple[str, ...] = ()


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


def muscle8() -> NetworkDef:
    """§5.3 muscle-targeted network (Table B.1)."""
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
    return NetworkDef("muscle8", cpgs, common, {m: 1.0 for m in MUSCLES_PER_LEG})


def joint6() -> NetworkDef:
    """§5.2 joint-targeted network (Table A.1)."""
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
    return NetworkDef("joint6", cpgs, common, weights)


def phase4() -> NetworkDef:
    """§5.4 phase-targeted network (Table B.2), without its reflexes."""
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
    return NetworkDef("phase4", cpgs, common, {m: b2_weight(m) for m in MUSCLES_PER_LEG})


def single_joint() -> NetworkDef:
    """§5.1 one hip CPG (Eq. 2.7), right leg only."""
    cpgs = (CPGDef("hip", ("iliopsoas",), ("glut_max",), (), (), ("angle",), joint="hip",
                   defaults=(("rg.V0", 1.0), ("rg.y0", 6.0), ("pf.w_rg", 1.0), ("pf.alpha", 5.0),
                             ("pf.theta", 0.0), ("mn.alpha", 20.0), ("mn.theta", 0.25),
                             ("mn.w_pf", 1.0), ("mn.w_pe", 1.0), ("mn.w_angle", 1.0),
                             ("sn_angle.alpha", 20.0), ("sn_angle.theta0", 0.2))),)
    # §5.1: eps 0.1, tau_m 0.5, tau_s 10, A_f 1, sigma_s 75 (0.6 Hz). sigma_f and W_o: the
    # Eq. 2.7 constants of §2.3.2 (sigma_f 3, W_o 0.2), not §5.1's printed 30 / 0.1: only they
    # reproduce Eq. 5.1 (docs/design-notes.md, "Frequency law").
    common = dict(tau_m=0.5, tau_s=10.0, sigma_f=3.0, A_f=1.0, eps=0.1, sigma_s=75.0, W_o=0.2)
    return NetworkDef("single_joint", cpgs, common,
                      {m: (1.0 if m in ("iliopsoas", "glut_max") else 0.0) for m in MUSCLES_PER_LEG},
                      rg_model="eq2.7", right_only=True, fixed=("rg.i_inj_phase",))
