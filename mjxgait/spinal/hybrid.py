"""CPG network + reflex controller, merged per muscle (thesis §5.4 / §5.5): the one place
where the two excitations meet.

The thesis walks its phase-targeted network without the harness by adding the reflex
balance controller and merging the two excitations muscle by muscle:

    u = max(u_CPG, sens_sens * u_reflex)          (thesis §5.4, Fig. 5.26; §5.5)

where ``sens_sens`` is the MLR's sensory-sensitivity signal (:mod:`mjxgait.spinal.mlr`).
:class:`HybridController` applies that rule to any CPG network of
:mod:`mjxgait.spinal.network` and any reflex controller with the controller interface
(``spec``, ``dt``, ``init(p)``, ``step(p, state, sensors, t) -> (state, u (18,), aux)``):
the balance reflexes :class:`mjxgait.spinal.reflex.ReflexController` (``phase4``, and the
option ``reflex = true`` of the other networks) or the gait reflexes (``muscle8_reflex``).
Its parameter vector is the CPG spec followed by the reflex spec (names ``reflex.*``); each
part reads its entries by name (index arrays built once from the names), so reordering the
specs changes nothing.

State: ``{"cpg": cpg state, "reflex": reflex state}``. aux: the CPG's aux plus
``u_reflex`` (18,) and the reflex aux under ``reflex.<key>``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import jax.numpy as jnp
import numpy as np

from mjxgait.core.errors import ConfigError
from mjxgait.core.params import ParamSpec
from mjxgait.spinal.controller import ControllerBase
from mjxgait.spinal.cpg_networks import NetworkDef, muscle8
from mjxgait.spinal.network import make_network
from mjxgait.spinal.reflex import DEFAULT_DELAYS, ReflexController, reflex_spec
from mjxgait.spinal.reflex_gait import make_from_options

MERGES = ("max", "sum")
GATES = ("none", "stance")
#: how the MLR start/stop signal theta_MLR reaches the reflexes: not at all ("none"), or
#: through the drive d = clip(1 - theta_MLR / 5, 0, 1) (1 walking, 0 at the thesis's
#: freezing value 5) scaling each swing leg's reflex excitation ("swing": the stance reflexes
#: keep the posture, the swing pathways stop with the CPGs) or every reflex ("all")
MLR_GATES = ("none", "swing", "all")
FREEZE_THETA = 5.0                  # theta_MLR that silences the CPGs (thesis §5.3.3)


def mlr_drive(theta_mlr):
    """Locomotor drive d = clip(1 - theta_MLR / 5, 0, 1) [1] of the reflex gate."""
    return jnp.clip(1.0 - jnp.asarray(theta_mlr, jnp.float32) / FREEZE_THETA, 0.0, 1.0)


@dataclass(frozen=True)
class HybridController(ControllerBase):
    """cpg: a :class:`mjxgait.spinal.network.SpinalController`; reflex: a
    reflex controller whose spec names start with ``reflex.``; merge: "max" (thesis) or
    "sum" (u = clip(u_CPG + sens_sens u_reflex, 0, 1), an option for comparison); gate:
    "none" or "stance" (each leg's reflex excitation times that leg's stance signal
    ``aux["stance"]`` (2,) of the reflex controller: the reflexes support the stance leg and
    balance the trunk, the CPGs alone drive swing); mlr_gate: "none", "swing" or "all"
    (:data:`MLR_GATES`): the MLR's theta_MLR also gates the reflexes, g = 1 - (1 - d)(1 -
    stance) per leg for "swing", g = d for "all", with d = :func:`mlr_drive`; at theta_MLR = 0
    g = 1 exactly, so the walking gait is unchanged bit for bit."""

    cpg: Any
    reflex: Any
    merge: str = "max"
    gate: str = "none"
    mlr_gate: str = "none"
    spec: ParamSpec = field(init=False, compare=False)
    _idx: tuple = field(init=False, compare=False, repr=False)

    def __post_init__(self):
        if self.merge not in MERGES:
            raise ValueError(f"merge must be one of {MERGES}, got {self.merge!r}")
        if self.gate not in GATES:
            raise ValueError(f"gate must be one of {GATES}, got {self.gate!r}")
        if self.mlr_gate not in MLR_GATES:
            raise ValueError(f"mlr_gate must be one of {MLR_GATES}, got {self.mlr_gate!r}")
        if abs(self.cpg.dt - self.reflex.dt) > 1e-12:
            raise ValueError(f"control ticks differ: cpg {self.cpg.dt} s, reflex {self.reflex.dt} s")
        bad = [n for n in self.reflex.spec.names if not n.startswith("reflex.")]
        if bad:
            raise ValueError(f"reflex parameter names must start with 'reflex.': {bad[:3]}")
        spec = self.cpg.spec + self.reflex.spec
        idx = tuple(np.asarray([spec.index(n) for n in part.spec.names], np.int32)
                    for part in (self.cpg, self.reflex))
        object.__setattr__(self, "spec", spec)
        object.__setattr__(self, "_idx", idx)

    # descriptive hooks of the CPG part (reports)
    @property
    def dt(self) -> float:
        return self.cpg.dt

    @property
    def arch(self) -> str:
        return self.cpg.arch

    @property
    def cpg_names(self) -> tuple[str, ...]:
        return self.cpg.cpg_names

    @property
    def rg_model(self) -> str:
        return self.cpg.rg_model

    @property
    def mlr(self):
        return self.cpg.mlr

    @property
    def signal_names(self) -> tuple[str, ...]:
        return self.cpg.signal_names

    def rhythm_signal(self, aux: dict):
        return self.cpg.rhythm_signal(aux)

    def rhythm_frequency(self, p) -> float | None:
        return self.cpg.rhythm_frequency(self.parts(p)[0])

    def rhythm_law(self, sigma_s: float) -> float | None:
        return self.cpg.rhythm_law(sigma_s)

    def parts(self, p):
        """(CPG vector, reflex vector) of a full hybrid vector ``p`` (n_all,)."""
        return p[self._idx[0]], p[self._idx[1]]

    def init(self, p):
        pc, pr = self.parts(p)
        return {"cpg": self.cpg.init(pc), "reflex": self.reflex.init(pr)}

    def step(self, p, state, sensors, t):
        pc, pr = self.parts(p)
        cs, u_cpg, aux = self.cpg.step(pc, state["cpg"], sensors, t)
        rs, u_ref, raux = self.reflex.step(pr, state["reflex"], sensors, t)
        if self.gate == "stance":
            n = u_ref.shape[-1] // 2
            u_ref = u_ref * jnp.repeat(raux["stance"], n)
        sig = self.cpg.mlr(t)
        if self.mlr_gate != "none":
            d = mlr_drive(sig.theta_mlr)
            n = u_ref.shape[-1] // 2
            g = d if self.mlr_gate == "all" else 1.0 - (1.0 - d) * (1.0 - raux["stance"])   # (2,)
            u_ref = u_ref * jnp.repeat(jnp.broadcast_to(g, (2,)), n)
        s = jnp.asarray(sig.sens_sens, jnp.float32)
        if self.merge == "max":
            u = jnp.maximum(u_cpg, s * u_ref)                              # §5.4
        else:
            u = jnp.clip(u_cpg + s * u_ref, 0.0, 1.0)
        aux = dict(aux, u_reflex=u_ref, **{f"reflex.{k}": v for k, v in raux.items()})
        return {"cpg": cs, "reflex": rs}, u, aux


def network_factory(make_def: Callable[[], NetworkDef], reflex: bool = False):
    """Registry factory of a CPG network architecture (``make_def``: a definition of
    :mod:`mjxgait.spinal.cpg_networks`). Options: ``coupling``, ``learn`` (see
    :func:`mjxgait.spinal.network.make_network`); ``reflex`` (bool, default the argument
    ``reflex``: true for phase4, §5.4): merge the §5.5 reflex balance controller (parameters
    ``reflex.*`` after the network's, SNG slope in the model's body weights) as
    u = max(u_CPG, sens_sens u_reflex); ``reflex_delays``: joint -> loop delay [s] pairs, None
    (no delay) or "default" (hip 5, knee 10, ankle 20 ms)."""
    def factory(opts: dict, ctx) -> ControllerBase:
        opts = dict(opts)
        net = make_def()
        with_reflex = opts.pop("reflex", reflex)
        delays = opts.pop("reflex_delays", "default")
        if with_reflex and net.right_only:
            raise ConfigError(f"controller.options for {net.name}: {net.name} has no reflex controller")
        body = ctx.needs_body(net.name) if with_reflex else None
        try:
            cpg = make_network(net, dt=ctx.dt, mlr=ctx.mlr, sigma_s=ctx.sigma_s, **opts)
            if not with_reflex:
                return cpg
            delays = DEFAULT_DELAYS if delays == "default" else delays
            rc = ReflexController(spec=reflex_spec("reflex", body_weight=body.body_weight), dt=ctx.dt,
                                  delays=tuple(dict(delays).items()) if delays else None)
            return HybridController(cpg, rc)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"controller.options for {net.name}: {e}") from None
    return factory


def make_muscle8_reflex(opts: dict, ctx) -> HybridController:
    """``controller.arch = "muscle8_reflex"``: the thesis 8-CPG network (§5.3) plus the gait
    reflex controller (:mod:`mjxgait.spinal.reflex_gait`, parameters ``reflex.*``). Options:
    ``variant`` ("gh2010" | "sg2015"), ``gate`` (default "stance"), ``merge`` (default
    "max", §5.4), ``mlr_gate`` (default "none", :data:`MLR_GATES`), ``delays`` (bool); the rest
    go to :func:`mjxgait.spinal.network.make_network`."""
    opts = dict(opts)
    gate, merge = opts.pop("gate", "stance"), opts.pop("merge", "max")
    mlr_gate = opts.pop("mlr_gate", "none")
    ropts = {k: opts.pop(k) for k in ("variant", "delays") if k in opts}
    rc = make_from_options(ropts, ctx.dt, ctx.needs_body("muscle8_reflex"))   # parameters reflex.*
    cpg = make_network(muscle8(), dt=ctx.dt, mlr=ctx.mlr, sigma_s=ctx.sigma_s, **opts)
    return HybridController(cpg, rc, merge=merge, gate=gate, mlr_gate=mlr_gate)


def from_config(opts: dict, ctx) -> HybridController:
    """Registry factory (``controller.arch = "muscle8_reflex"``), see :func:`make_muscle8_reflex`."""
    try:
        return make_muscle8_reflex(opts, ctx)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"controller.options for muscle8_reflex: {e}") from None
