"""One CPG unit RG -> PF -> MN (thesis Fig. 2.2b, §2.3, §3.4.2) for a flexor/extensor pair
of muscle groups, described as data (:class:`CPGDef`) and evaluated for both legs at once.

Every per-leg signal here has shape (2,) = [right, left]; half-centre pairs (2, 2) =
[leg, (F, E)]. Parameters are shared by both legs and read by name through a getter
``g(name) -> scalar`` (see :class:`mjxgait.spinal.network.SpinalController`), so the same code
serves every architecture.

Afferents (§3.4.2), per muscle group, taken from the group's *sensing* muscle (the first
muscle listed) and passed through a sensory neuron (Eq. 2.9) with this CPG's SN params:
  Ia = max(0, lengthening velocity) [l_opt/s]  -> excites its own MN (stretch reflex that
       limits joint velocity, §3.4.2.1)
  Ib = force / F_max                           -> inhibits the opposite MN (§5.3, "inhibits
       opposing motoneurons")
  II = normalised length, flexor side only     -> excites the extensor MN (§2.4, §3.4.2.3)
  angle = joint angle (single-joint only, §5.1) -> SN_F(angle), SN_E(-angle) inhibit their
       own MN, softly limiting the joint (thesis: ±0.5 rad)
Exteroceptors (computed by the network, inputs to PF): GF/GB = toe/heel force of the same
leg, FF/FB = SN of +-(trunk angle + K_dt * trunk angular velocity), K_dt = 0.03.

Signs: every weight parameter is >= 0; the sign of a link is data (``Link.sign``), so
"inhibitory" is part of the architecture, not of the search space.
"""
from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from mjxgait.spinal.neurons import mn, pf, sn
from mjxgait.core.params import Param
from mjxgait.core.types import JOINTS_PER_LEG

AFFERENTS = ("ia", "ib", "ii", "angle")


@dataclass(frozen=True)
class Link:
    """One input of a PF neuron: ``source`` is an exteroceptor ("GF", "GB", "FF", "FB") or
    ``"ia:<cpg>:<F|E>"`` (the SN Ia output of another CPG of the same leg, a "virtual
    neuron" SH1/SH2/SHK of §5.3-5.4); ``weight`` is the parameter name below the CPG prefix."""

    source: str
    weight: str
    sign: float = 1.0


@dataclass(frozen=True)
class CPGDef:
    """A CPG type (shared by both legs).

    flexors/extensors: muscle names of MUSCLES_PER_LEG driven by the F/E half-centre; the
      first one is the sensing muscle of that side's afferents.
    pf_f/pf_e: inputs of the F/E PF neuron.
    afferents: subset of AFFERENTS feeding the MNs.
    contra: W_c coupling of this CPG's flexor RG with the other leg's (Hip1/Hip/HK).
    joint: joint name ("hip", ...) for the "angle" afferent.
    defaults: per-parameter default overrides ((name, value), ...), names below the prefix.
    """

    name: str
    flexors: tuple[str, ...]
    extensors: tuple[str, ...]
    pf_f: tuple[Link, ...] = ()
    pf_e: tuple[Link, ...] = ()
    afferents: tuple[str, ...] = ("ia",)
    contra: bool = False
    joint: str | None = None
    defaults: tuple[tuple[str, float], ...] = ()


# name: (default, lower, upper, free, doc). Defaults are generic; architectures override
# them with table values via CPGDef.defaults.
_CPG_PARAMS = {
    "rg.V0": (0.0, -15.0, 15.0, True, "initial V of the right flexor half-centre (E = -V0, left = mirrored)"),
    "rg.y0": (3.0, -15.0, 15.0, True, "initial y of the right flexor half-centre"),
    "rg.i_inj_phase": (0.0, 0.0, 6.2832, True, "phase P of the injected sine [rad] (Table B.1 'i_inj P')"),
    "pf.w_rg": (1.0, 0.0, 10.0, True, "W_RG->PF (Eq. 2.10; Table A.1/B.1 'Wm', our reading)"),
    "pf.alpha": (10.0, 0.1, 60.0, True, "PF slope (Eq. 2.10), scaled by alpha_MLR"),
    "pf.theta": (0.0, -5.0, 5.0, True, "PF threshold (Eq. 2.10), shifted by theta_MLR"),
    "mn.alpha": (10.0, 0.1, 60.0, True, "MN slope (Eq. 2.11)"),
    "mn.theta": (1.0, -5.0, 30.0, True, "MN threshold (Eq. 2.11)"),
    "mn.w_pf": (5.0, 0.0, 80.0, True, "W_PF->MN of the flexor side (Table B.1 'Wpf')"),
    "mn.w_pe": (5.0, 0.0, 80.0, True, "W_PF->MN of the extensor side (Table B.1 'Wpe')"),
    "mn.w_ia": (0.2, 0.0, 20.0, True, "SN Ia -> own MN (Table B.1 'Wsia')"),
    "mn.w_ib": (1.0, 0.0, 20.0, True, "SN Ib -> opposite MN, inhibitory ('Wsib')"),
    "mn.w_ii": (0.5, 0.0, 20.0, True, "SN II (flexor) -> extensor MN ('Wsii')"),
    "mn.w_angle": (1.0, 0.0, 20.0, True, "joint-angle SN -> own MN, inhibitory (§5.1)"),
    "sn_ia.alpha": (20.0, 1.0, 200.0, True, "SN Ia slope [s/l_opt]"),
    "sn_ia.theta0": (0.5, 0.0, 3.0, True, "SN Ia onset [l_opt/s]"),
    "sn_ib.alpha": (10.0, 1.0, 200.0, True, "SN Ib slope [1/F_max]"),
    "sn_ib.theta0": (0.3, 0.0, 2.0, True, "SN Ib onset [F_max]"),
    "sn_ii.alpha": (20.0, 1.0, 200.0, True, "SN II slope [1/l_opt]"),
    "sn_ii.theta0": (1.0, 0.0, 2.0, True, "SN II onset [l_opt]"),
    "sn_angle.alpha": (20.0, 1.0, 200.0, True, "joint-angle SN slope [1/rad]"),
    "sn_angle.theta0": (0.2, 0.0, 1.5, True, "joint-angle SN onset [rad]"),
}
_LINK_BOUNDS = (0.0, 40.0)
_AFF_PARAMS = {"ia": ("mn.w_ia", "sn_ia.alpha", "sn_ia.theta0"),
               "ib": ("mn.w_ib", "sn_ib.alpha", "sn_ib.theta0"),
               "ii": ("mn.w_ii", "sn_ii.alpha", "sn_ii.theta0"),
               "angle": ("mn.w_angle", "sn_angle.alpha", "sn_angle.theta0")}


def cpg_param_entries(c: CPGDef, fixed: tuple[str, ...] = ()) -> list[Param]:
    """Param entries ``<cpg>.<name>`` of one CPG type: RG init, PF, MN, its afferents' SNs and
    one weight per PF link. ``fixed``: names (below the prefix) to mark not free."""
    names = ["rg.V0", "rg.y0", "rg.i_inj_phase", "pf.w_rg", "pf.alpha", "pf.theta",
             "mn.alpha", "mn.theta", "mn.w_pf", "mn.w_pe"]
    for a in c.afferents:
        names += list(_AFF_PARAMS[a])
    dflt = dict(c.defaults)
    out = []
    for n in names:
        d, lo, hi, free, doc = _CPG_PARAMS[n]
        out.append(Param(f"{c.name}.{n}", float(dflt.get(n, d)), lo, hi, free and n not in fixed, doc))
    seen = set()
    for ln in c.pf_f + c.pf_e:
        if ln.weight in seen:
            continue
        seen.add(ln.weight)
        out.append(Param(f"{c.name}.{ln.weight}", float(dflt.get(ln.weight, 1.0)), *_LINK_BOUNDS,
                         ln.weight not in fixed, f"PF link weight from {ln.source}"))
    unknown = set(dflt) - {p.name.split(".", 1)[1] for p in out}
    if unknown:
        raise ValueError(f"CPG {c.name}: defaults for unknown parameters {sorted(unknown)}")
    return out


def cpg_sensory(c: CPGDef, g, muscle_idx, sensors) -> dict:
    """SN outputs of this CPG's afferents, each (2,) [right, left].

    ``muscle_idx``: dict muscle name -> index in MUSCLES_PER_LEG; ``sensors``: a
    :class:`mjxgait.core.types.Sensors` of one candidate. Keys: ``ia_F, ia_E, ib_F, ib_E, ii_F,
    angle_F, angle_E`` (only those in ``c.afferents``)."""
    out = {}
    f, e = muscle_idx[c.flexors[0]], muscle_idx[c.extensors[0]]
    per_leg = lambda x: jnp.reshape(x, (2, -1))
    pre = c.name
    if "ia" in c.afferents:
        v = jnp.maximum(per_leg(sensors.muscle_velocity), 0.0)           # Ia = max(0, lengthening)
        a, t0 = g(f"{pre}.sn_ia.alpha"), g(f"{pre}.sn_ia.theta0")
        out["ia_F"], out["ia_E"] = sn(v[:, f], a, t0), sn(v[:, e], a, t0)
    if "ib" in c.afferents:
        F = per_leg(sensors.muscle_force)
        a, t0 = g(f"{pre}.sn_ib.alpha"), g(f"{pre}.sn_ib.theta0")
        out["ib_F"], out["ib_E"] = sn(F[:, f], a, t0), sn(F[:, e], a, t0)
    if "ii" in c.afferents:
        L = per_leg(sensors.muscle_length)
        out["ii_F"] = sn(L[:, f], g(f"{pre}.sn_ii.alpha"), g(f"{pre}.sn_ii.theta0"))
    if "angle" in c.afferents:
        q = per_leg(sensors.joint_angle)[:, JOINTS_PER_LEG.index(c.joint)]
        a, t0 = g(f"{pre}.sn_angle.alpha"), g(f"{pre}.sn_angle.theta0")
        out["angle_F"], out["angle_E"] = sn(q, a, t0), sn(-q, a, t0)
    return out


def _pf_inputs(c: CPGDef, links, g, ext: dict):
    if not links:
        return jnp.zeros((2, 0)), jnp.zeros((0,))
    S = jnp.stack([ext[ln.source] for ln in links], -1)                # (2, n)
    W = jnp.stack([ln.sign * g(f"{c.name}.{ln.weight}") for ln in links])
    return S, W


def cpg_layers(c: CPGDef, g, rg_out, ext: dict, own: dict, alpha_mlr, theta_mlr):
    """PF and MN layers of one CPG type for both legs.

    Args:
      rg_out: (2, 2) RG output [leg, (F, E)] (y for Eq. 2.8, V for Eq. 2.7).
      ext: exteroceptor and inter-CPG signals, each (2,) (keys as in Link.source).
      own: this CPG's afferent SNs from :func:`cpg_sensory`.
      alpha_mlr, theta_mlr: scalars from the MLR.
    Returns: (pf (2, 2), mn (2, 2)), all in [0, 1].
    """
    pre = c.name
    w_rg, pa, pt = g(f"{pre}.pf.w_rg"), g(f"{pre}.pf.alpha"), g(f"{pre}.pf.theta")
    pfs = []
    for k, links in enumerate((c.pf_f, c.pf_e)):
        S, W = _pf_inputs(c, links, g, ext)
        pfs.append(pf(rg_out[:, k], w_rg, S, W, len(links), pa, pt, alpha_mlr, theta_mlr))
    # MN inputs (Eq. 2.11): (signal, weight, sign) per side
    zero = jnp.zeros(2)
    mf, me = [], []
    if "ia" in c.afferents:
        w = g(f"{pre}.mn.w_ia")
        mf.append((own["ia_F"], w)); me.append((own["ia_E"], w))
    if "ib" in c.afferents:
        w = g(f"{pre}.mn.w_ib")
        mf.append((own["ib_E"], -w)); me.append((own["ib_F"], -w))
    if "ii" in c.afferents:
        me.append((own["ii_F"], g(f"{pre}.mn.w_ii")))
    if "angle" in c.afferents:
        w = g(f"{pre}.mn.w_angle")
        mf.append((own["angle_F"], -w)); me.append((own["angle_E"], -w))
    ma, mt = g(f"{pre}.mn.alpha"), g(f"{pre}.mn.theta")
    mns = []
    for pf_out, w_pf, ins in ((pfs[0], g(f"{pre}.mn.w_pf"), mf), (pfs[1], g(f"{pre}.mn.w_pe"), me)):
        S = jnp.stack([s for s, _ in ins], -1) if ins else zero[:, None][:, :0]
        W = jnp.stack([jnp.asarray(w) for _, w in ins]) if ins else jnp.zeros((0,))
        mns.append(mn(pf_out, w_pf, S, W, len(ins), ma, mt))
    return jnp.stack(pfs, -1), jnp.stack(mns, -1)
