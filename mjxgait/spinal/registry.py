"""The architectures: ``{controller.arch name: Architecture(factory, doc)}``, the one table of
them, and :func:`make`, the one constructor (``mjxgait.make_controller``). Config validation
(:mod:`mjxgait.scenario.config` reads this file's ``REGISTRY`` literal for the choices of
``controller.arch``), :func:`mjxgait.scenario.experiment.make_controller_from_config` and the
README's architecture table (:func:`markdown_table`, checked by a test) all read
:data:`REGISTRY`.

A factory is ``factory(options, ctx) -> Controller``: ``options`` the ``controller.options``
table (a dict it validates, raising :class:`~mjxgait.core.errors.ConfigError`), ``ctx`` a
:class:`BuildContext` (control tick, MLR schedules, constant sigma_s, the model's body facts).

Adding a controller is one module plus one registration line: write ``spinal/mine.py`` with
the controller (a frozen dataclass deriving from
:class:`~mjxgait.spinal.controller.ControllerBase` with ``spec``, ``dt``, ``init``, ``step``)
and ``from_config(options, ctx)``, then add to :data:`REGISTRY` ::

    "mine": Architecture("mjxgait.spinal.mine:from_config", "one line for the README table"),

(the factory by location: no import line; ``docs/extending.md`` shows the whole diff). Config validation, ``mjxgait.make_controller("mine")``,
the experiment and the tests that run every registered architecture pick it up; the README
table is regenerated from :func:`markdown_table`. A new CPG network is a
:class:`~mjxgait.spinal.cpg_networks.NetworkDef` function registered through
:func:`~mjxgait.spinal.hybrid.network_factory`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from mjxgait.core.controller import Controller
from mjxgait.core.errors import ConfigError
from mjxgait.core.resolve import resolve
from mjxgait.spinal import cpg_networks, hybrid, openloop, reflex, reflex_gait, scone_gait
from mjxgait.spinal.mlr import MLRConfig


@dataclass(frozen=True)
class BuildContext:
    """What a factory may use besides its options.

    dt: control tick [s] (``sim.control_dt``); mlr: the MLR schedules; sigma_s: constant
    sigma_s for every CPG (``mlr.sigma_s`` > 0) or None; body: the model's
    :class:`mjxgait.body.model.BodyFacts` (body weight, segment lengths and offsets) or None
    for a controller that needs none (:meth:`needs_body`).
    """

    dt: float
    mlr: MLRConfig = MLRConfig()
    sigma_s: float | None = None
    body: Any = None

    def needs_body(self, arch: str):
        """``body``, or ConfigError when the builder passed none."""
        if self.body is None:
            raise ConfigError(f"controller {arch!r} needs the model's body facts: pass "
                              "body=<mjxgait.body.model.BodyFacts> (GaitModel.facts, body_facts(name))")
        return self.body


Factory = Callable[[dict, BuildContext], Controller]


@dataclass(frozen=True)
class Architecture:
    """factory: ``(options, ctx) -> Controller``, or its location ``"package.module:function"``
    (imported on first use, :func:`mjxgait.core.resolve.resolve`); doc: one line for the
    README table."""

    factory: Factory | str
    doc: str


_net = hybrid.network_factory

REGISTRY: dict[str, Architecture] = {
    "openloop": Architecture(openloop.from_config, "one smooth burst per muscle and cycle, no sensors (baseline)"),
    "single_joint": Architecture(_net(cpg_networks.single_joint), "§5.1 one hip CPG (Eq. 2.7), right leg only"),
    "joint6": Architecture(_net(cpg_networks.joint6), "§5.2 hip, knee, ankle CPG per leg (Eq. 2.8)"),
    "muscle8": Architecture(_net(cpg_networks.muscle8), "§5.3 muscle-targeted Hip1, Hip2, Knee, Ankle CPGs per leg"),
    "phase4": Architecture(_net(cpg_networks.phase4, reflex=True), "§5.4 phase-targeted HK, KA CPGs + the §5.5 reflexes"),
    "reflex": Architecture(reflex.from_config, "§5.5 reflex balance controller alone (standing)"),
    "reflex_gait": Architecture(reflex_gait.from_config, "reflex walking: Geyer & Herr 2010 or Song & Geyer 2015"),
    "muscle8_reflex": Architecture(hybrid.from_config, "muscle8 network + reflex_gait, u = max(u_CPG, sens_sens u_reflex)"),
    "scone_gait": Architecture(scone_gait.from_config, "SCONE GaitStateController, 5 gait states, Muscle/Dof reflexes (f0914m.GH2010v7)"),
}

ARCH_NAMES: tuple[str, ...] = tuple(REGISTRY)


def make(arch: str, options: Mapping | None = None, *, dt: float = 0.005,
         mlr: MLRConfig | Mapping | None = None, sigma_s: float | None = None,
         body: Any = None) -> Controller:
    """The controller ``arch`` (a key of :data:`REGISTRY`) built by its factory.

    options: the ``controller.options`` table; dt: control tick [s]; mlr: an
    :class:`~mjxgait.spinal.mlr.MLRConfig` or the ``mlr.schedules`` table (default: constant
    signals); sigma_s: constant sigma_s for every CPG (config ``mlr.sigma_s``) or None; body:
    the model's :class:`mjxgait.body.model.BodyFacts` (``GaitModel.facts``), required by the
    controllers that use the body weight or leg geometry (phase4, reflex, reflex_gait,
    muscle8_reflex, scone_gait; ConfigError without it). Unknown name or bad options ->
    ConfigError.
    """
    if arch not in REGISTRY:
        raise ConfigError(f"unknown controller.arch {arch!r}; known: {list(REGISTRY)}")
    if not isinstance(mlr, MLRConfig):
        try:
            mlr = MLRConfig.from_dict(mlr or {})
        except ValueError as e:
            raise ConfigError(f"mlr.schedules: {e}") from None
    ctx = BuildContext(dt=float(dt), mlr=mlr, sigma_s=sigma_s, body=body)
    return resolve(REGISTRY[arch].factory)(dict(options or {}), ctx)


def markdown_table() -> str:
    """The README's architecture table, one row per registered architecture."""
    rows = ["| `controller.arch` | what it is |", "|---|---|"]
    rows += [f"| `{name}` | {a.doc} |" for name, a in REGISTRY.items()]
    return "\n".join(rows)
