"""The controller contract: what :func:`mjxgait.body.sim.rollout` drives and what reports read.

A controller is a frozen (hashable) object, a static argument of the jitted rollout, with

* ``spec``: its :class:`~mjxgait.core.params.ParamSpec`; a candidate is one full vector
  ``p`` of shape ``(spec.n_all,)`` (float32), read by name (``spec.view(p)``);
* ``dt``: the control tick [s] (``sim.control_dt``);
* ``init(p) -> state``: the controller state at t = 0, any pytree of arrays;
* ``step(p, state, sensors, t) -> (state, u, aux)``: one tick at time ``t`` [s] from
  :class:`~mjxgait.core.types.Sensors`; ``u`` (18,) muscle excitations in [0, 1],
  MUSCLE_NAMES order (right leg, then left); ``aux`` a dict of arrays recorded at record
  rate (the rollout stacks them to (T, ...));

and the descriptive hooks that reports use instead of probing for attributes:

* ``signal_names``: names of the rhythm units, the axis ``k`` of ``aux["rg"|"pf"|"mn"]``
  (2 legs, k, 2 [F, E]); () for a controller without them;
* ``rhythm_signal(aux) -> (T, 2) | None``: flexor and extensor output of the right-leg
  first rhythm generator (the hip CPG of every network, §5.1-5.4) from recorded ``aux``,
  or None without a rhythm generator;
* ``rhythm_frequency(p) -> float | None``: the rhythm frequency [Hz] fixed by the
  parameters (the open-loop burst rate 1/period), None where it must be measured;
* ``rhythm_law(sigma_s) -> float | None``: the frequency [Hz] an analytic law predicts for a
  constant sigma_s (Eq. 5.1 for the Eq. 2.7 RG of §5.1), None where none applies.

:class:`Controller` is a ``typing.Protocol`` (structural: ``isinstance(c, Controller)``
checks the members). :class:`mjxgait.spinal.controller.ControllerBase` gives the hooks'
"nothing to report" defaults. The protocol lives in ``core`` because ``body`` (below the
controllers' layer ``spinal``) types its rollout with it.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from mjxgait.core.params import ParamSpec
from mjxgait.core.types import Sensors


@runtime_checkable
class Controller(Protocol):
    """See the module docstring for shapes and units."""

    spec: ParamSpec
    dt: float

    def init(self, p) -> Any: ...

    def step(self, p, state: Any, sensors: Sensors, t) -> tuple[Any, Any, dict]: ...

    @property
    def signal_names(self) -> tuple[str, ...]: ...

    def rhythm_signal(self, aux: dict): ...

    def rhythm_frequency(self, p) -> float | None: ...

    def rhythm_law(self, sigma_s: float) -> float | None: ...
