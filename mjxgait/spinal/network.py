"""The controller that runs a CPG network architecture (:class:`~mjxgait.spinal.cpg_networks.NetworkDef`,
thesis ch. 5): the parameter vector of an architecture and one control tick of its RGs
(Eq. 2.7 / 2.8, RK4), exteroceptors, PF and MN layers (:mod:`mjxgait.spinal.cpg`) and the
MN -> muscle weights.

Parameter names: ``rg.*`` (shared RG constants), ``snf.*`` / ``sng.*`` (fall and ground
SNs), ``<cpg>.*`` (:func:`mjxgait.spinal.cpg.cpg_param_entries`), ``muscle.<m>.w``; every
CPG and parameter is shared by both legs; the left leg starts in anti-phase (its initial RG
state is the right one negated, i.e. left F = right E). Exteroceptors: FF = SN(phi),
FB = SN(-phi), phi = trunk_angle + K_DT * trunk_angvel (§3.4.2.5, trunk angle
forward-positive); GF/GB = toe/heel force [BW] of the same leg.

The reflexes of the phase-4 architecture are not here: the registry builds it as a
:class:`mjxgait.spinal.hybrid.HybridController` of this network and the reflex controller.
"""
from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from mjxgait.core.params import Param, ParamSpec
from mjxgait.core.types import MUSCLES_PER_LEG, N_MUSCLES, Sensors
from mjxgait.spinal.controller import ControllerBase, rhythm_signal_of_rg
from mjxgait.spinal.cpg import CPGDef, cpg_layers, cpg_param_entries, cpg_sensory
from mjxgait.spinal.cpg_networks import NetworkDef
from mjxgait.spinal.mlr import MLRConfig
from mjxgait.spinal.neurons import RGParams, RGState, eq51_frequency, exteroceptors, rg_deriv, rg_vdp_deriv, rk4

K_DT = 0.03          # §3.4.2.5 derivative gain of the vestibular signal [s]
_MIDX = {m: i for i, m in enumerate(MUSCLES_PER_LEG)}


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


def build_spec(net: NetworkDef) -> ParamSpec:
    """The ParamSpec of a network: shared RG/SN entries, each CPG's entries, muscle weights."""
    entries = _common_entries(net.common, net.rg_model)
    for c in net.cpgs:
        entries += cpg_param_entries(c, fixed=net.fixed)
    driven = {m for c in net.cpgs for m in c.flexors + c.extensors}
    for m in MUSCLES_PER_LEG:
        w = net.weights[m] if m in driven else 0.0
        entries.append(Param(f"muscle.{m}.w", w, 0.0, 2.0, m in driven and w > 0,
                             "MN -> muscle excitation weight"))
    return ParamSpec(tuple(entries))


@dataclass(frozen=True)
class SpinalController(ControllerBase):
    """:class:`~mjxgait.core.controller.Controller` of a CPG network (a :class:`NetworkDef`
    built by :func:`make_network`).

    State: ``{"rg": RGState with fields (2 legs, n_cpg, 2)}``.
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

    def init(self, p):
        g = self._g(p)
        V0 = jnp.stack([g(f"{c}.rg.V0") for c in self.cpg_names])
        y0 = jnp.stack([g(f"{c}.rg.y0") for c in self.cpg_names])
        Vr, yr = jnp.stack([V0, -V0], -1), jnp.stack([y0, -y0], -1)     # E mirrors F
        V, y = jnp.stack([Vr, -Vr]), jnp.stack([yr, -yr])                # left = anti-phase
        ones = jnp.ones_like(V)
        rg = RGState(V, y, jnp.zeros_like(V), g("rg.A_f") * ones, g("rg.eps") * ones)
        return {"rg": rg}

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
        aux = {"rg": rg_out, "pf": pf_all, "mn": mn_all, "sigma_s": sigma_s[0, 0],
               "theta_mlr": jnp.asarray(sig.theta_mlr, jnp.float32), "u_cpg": u}
        return {"rg": rg}, u, aux


def make_network(net: NetworkDef, *, dt: float = 0.005, mlr: MLRConfig | None = None,
                 coupling: str = "gated_v", learn: bool = True,
                 sigma_s: float | None = None) -> SpinalController:
    """The controller of network ``net`` (a :mod:`mjxgait.spinal.cpg_networks` definition).

    dt: control tick [s]. mlr: upper-controller schedules (default: constants).
    coupling: RG half-centre coupling form, see :mod:`mjxgait.spinal.neurons`.
    learn: integrate the learning rules (Hebbian sigma_s, A_f, eps); they only act when
      i_inj != 0 (A_f also drifts at mu = 1e-6, negligibly).
    sigma_s: constant sigma_s for every CPG (overrides the MLR schedule; config ``mlr.sigma_s``).
    """
    mlr = mlr or MLRConfig()
    if sigma_s is not None:
        mlr = mlr.with_sigma_s(sigma_s)
    return SpinalController(net.name, build_spec(net), float(dt), mlr, net.cpgs, net.rg_model,
                            coupling, learn, right_only=net.right_only)
