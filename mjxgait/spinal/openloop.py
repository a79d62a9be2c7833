"""Open-loop periodic excitation: the simplest controller, for the foundation slice and as
a baseline for the spinal network.

Each muscle m (shared by both legs) gets one smooth burst per gait cycle:

    u_m(t) = tonic_m + amp_m * bump((phase(t) - onset_m) / width_m),
    bump(x) = 0.5 (1 + cos(pi x)) for |x| < 1 else 0,

with phase(t) = t / period in cycles, wrapped to [-0.5, 0.5) around the onset; the left leg
is the right leg shifted by half a cycle. 9 muscles x (tonic, amp, onset, width) + period
= 37 parameters.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import jax.numpy as jnp

from mjxgait.core.errors import ConfigError
from mjxgait.core.params import Param, ParamSpec
from mjxgait.core.types import MUSCLES_PER_LEG, Sensors
from mjxgait.spinal.controller import ControllerBase

# Rough stance/swing timing of each muscle in % of the cycle from right heel strike,
# read off the human EMG (Falisse 2019 subject 1 and Perry's gait atlas); only starting
# values for the search.
_ONSET = {"hamstrings": 0.95, "bifemsh": 0.85, "glut_max": 0.02, "iliopsoas": 0.6,
          "rect_fem": 0.05, "vasti": 0.05, "gastroc": 0.35, "soleus": 0.3, "tib_ant": 0.7}


def openloop_spec(prefix: str = "ol") -> ParamSpec:
    entries = [Param(f"{prefix}.period", 1.1, 0.6, 2.0, doc="gait cycle [s]")]
    for m in MUSCLES_PER_LEG:
        entries += [
            Param(f"{prefix}.{m}.tonic", 0.02, 0.0, 0.3, doc="baseline excitation"),
            Param(f"{prefix}.{m}.amp", 0.3, 0.0, 1.0, doc="burst amplitude"),
            Param(f"{prefix}.{m}.onset", _ONSET[m], 0.0, 1.0, doc="burst centre [cycle]"),
            Param(f"{prefix}.{m}.width", 0.2, 0.05, 0.5, doc="burst half-width [cycle]"),
        ]
    return ParamSpec(tuple(entries))


@dataclass(frozen=True)
class OpenLoopController(ControllerBase):
    """:class:`~mjxgait.core.controller.Controller` that ignores sensors; state = ().

    spec: :func:`openloop_spec` of ``prefix`` (any order: read by name); dt: tick [s].
    aux: ``phase`` () right-leg cycle phase in [0, 1).
    """

    dt: float = 0.005
    spec: ParamSpec = field(default_factory=openloop_spec)
    prefix: str = "ol"

    def init(self, p):
        return ()

    def step(self, p, state, sensors: Sensors, t):
        v = self.spec.view(p).sub(self.prefix)
        period = v["period"]
        q = lambda k: v.vector([f"{m}.{k}" for m in MUSCLES_PER_LEG])   # noqa: E731  (9,)
        tonic, amp, onset, width = q("tonic"), q("amp"), q("onset"), q("width")
        phase_r = t / period
        out = []
        for leg_shift in (0.0, 0.5):               # right, then left (half a cycle later)
            x = phase_r - leg_shift - onset
            x = x - jnp.round(x)                   # wrap to [-0.5, 0.5]
            r = jnp.clip(jnp.abs(x) / width, 0.0, 1.0)
            out.append(tonic + amp * 0.5 * (1.0 + jnp.cos(jnp.pi * r)))
        u = jnp.clip(jnp.concatenate(out), 0.0, 1.0)
        return state, u, {"phase": jnp.mod(phase_r, 1.0)}

    def rhythm_frequency(self, p) -> float:
        """Burst rate 1 / period [Hz]."""
        return 1.0 / float(self.spec.view(p)[f"{self.prefix}.period"])


def from_config(opts: dict, ctx) -> OpenLoopController:
    """Registry factory (``controller.arch = "openloop"``): no options."""
    if opts:
        raise ConfigError(f"controller.options: openloop takes none, got {sorted(opts)}")
    return OpenLoopController(dt=ctx.dt)
