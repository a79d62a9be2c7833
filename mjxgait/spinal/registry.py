"""The architectures: ``{controller.arch name: Architecture(factory, doc)}``, the one list of
them. Config validation (:mod:`mjxgait.scenario.config`, the choices of ``controller.arch``),
:func:`mjxgait.scenario.experiment.make_controller_from_config` and the README's architecture
table (:func:`markdown_table`, checked by a test) all read :data:`REGISTRY`.

A factory is ``factory(options, ctx) -> Controller``: ``options`` the ``controller.options``
table (a dict it validates, raising :class:`~mjxgait.core.errors.ConfigError`), ``ctx`` a
:class:`BuildContext`. Adding a controller is a new module with its controller class and
factory, plus one entry here.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, Callable

from mjxgait.core.controller import Controller
from mjxgait.core.errors import ConfigError
from mjxgait.spinal import hybrid, network, openloop, reflex, reflex_gait, scone_gait


@dataclass(frozen=True)
class BuildContext:
    """What a factory may use besides its options.

    dt: control tick [s] (``sim.control_dt``); schedules: the ``mlr.schedules`` table (raw;
    :meth:`mlr` parses it); sigma_s: constant sigma_s for every CPG (``mlr.sigma_s`` > 0) or
    None; gm: the loaded :class:`mjxgait.body.model.GaitModel` (its body weight and segment
    lengths) or None.
    """

    dt: float
    schedules: dict = field(default_factory=dict)
    sigma_s: float | None = None
    gm: Any = None

    def mlr(self):
        """:class:`mjxgait.spinal.mlr.MLRConfig` of ``schedules`` (ConfigError if invalid)."""
        from mjxgait.spinal.mlr import MLRConfig
        try:
            return MLRConfig.from_dict(self.schedules)
        except ValueError as e:
            raise ConfigError(f"mlr.schedules: {e}") from None


Factory = Callable[[dict, BuildContext], Controller]


@dataclass(frozen=True)
class Architecture:
    """factory: ``(options, ctx) -> Controller``; doc: one line for the README table."""

    factory: Factory
    doc: str


_net = lambda arch: functools.partial(network.from_config, arch)    # noqa: E731

REGISTRY: dict[str, Architecture] = {
    "openloop": Architecture(openloop.from_config, "one smooth burst per muscle and cycle, no sensors (baseline)"),
    "single_joint": Architecture(_net("single_joint"), "§5.1 one hip CPG (Eq. 2.7), right leg only"),
    "joint6": Architecture(_net("joint6"), "§5.2 hip, knee, ankle CPG per leg (Eq. 2.8)"),
    "muscle8": Architecture(_net("muscle8"), "§5.3 muscle-targeted Hip1, Hip2, Knee, Ankle CPGs per leg"),
    "phase4": Architecture(_net("phase4"), "§5.4 phase-targeted HK, KA CPGs + the §5.5 reflexes"),
    "reflex": Architecture(reflex.from_config, "§5.5 reflex balance controller alone (standing)"),
    "reflex_gait": Architecture(reflex_gait.from_config, "reflex walking: Geyer & Herr 2010 or Song & Geyer 2015"),
    "muscle8_reflex": Architecture(hybrid.from_config, "muscle8 network + reflex_gait, u = max(u_CPG, sens_sens u_reflex)"),
    "scone_gait": Architecture(scone_gait.from_config, "SCONE GaitStateController, 5 gait states, Muscle/Dof reflexes (f0914m.GH2010v7)"),
}

ARCH_NAMES: tuple[str, ...] = tuple(REGISTRY)


def make(arch: str, options: dict | None = None, ctx: BuildContext | None = None) -> Controller:
    """The controller ``arch`` built by its factory (unknown name -> ConfigError)."""
    if arch not in REGISTRY:
        raise ConfigError(f"unknown controller.arch {arch!r}; known: {list(REGISTRY)}")
    return REGISTRY[arch].factory(dict(options or {}), ctx or BuildContext(dt=0.005))


def markdown_table() -> str:
    """The README's architecture table, one row per registered architecture."""
    rows = ["| `controller.arch` | what it is |", "|---|---|"]
    rows += [f"| `{name}` | {a.doc} |" for name, a in REGISTRY.items()]
    return "\n".join(rows)
