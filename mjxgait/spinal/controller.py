"""The controller protocol (defined in :mod:`mjxgait.core.controller`, re-exported here) and
:class:`ControllerBase`, the defaults of its descriptive hooks for controllers without a
rhythm generator.

Every controller of this layer (open loop, the CPG networks, the reflex controllers, the
hybrid) derives from :class:`ControllerBase` and implements ``spec``, ``dt``, ``init`` and
``step``; those with rhythm generators override the hooks. The architecture names and
their factories are in :mod:`mjxgait.spinal.registry`.
"""
from __future__ import annotations

import numpy as np

from mjxgait.core.controller import Controller

__all__ = ["Controller", "ControllerBase", "rhythm_signal_of_rg"]


class ControllerBase:
    """Hook defaults of :class:`~mjxgait.core.controller.Controller`: no rhythm units, no
    rhythm signal, no frequency fixed by the parameters, no analytic frequency law."""

    @property
    def signal_names(self) -> tuple[str, ...]:
        return ()

    def rhythm_signal(self, aux: dict):
        return None

    def rhythm_frequency(self, p) -> float | None:
        return None

    def rhythm_law(self, sigma_s: float) -> float | None:
        return None


def rhythm_signal_of_rg(aux: dict):
    """(T, 2) [F, E] RG output of the right leg's first CPG from ``aux["rg"]`` (T, 2 legs,
    n_cpg, 2), or None when ``aux`` has no ``rg``."""
    if "rg" not in aux:
        return None
    return np.asarray(aux["rg"])[:, 0, 0]
