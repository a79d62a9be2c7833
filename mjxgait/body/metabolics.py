"""Muscle energy expenditure: Bhargava et al. 2004, as OpenSim 4.6's
``Bhargava2004SmoothedMuscleMetabolics`` computes it (defaults, no smoothing), checked
against that probe in ``tests/test_muscle_opensim.py``.

Per muscle of mass m = F_max / sigma * rho * l_opt (sigma = 0.25 MPa, rho = 1059.7 kg/m^3),
slow-twitch fraction r (0.5), excitation u, activation a, fibre velocity v [m/s] (< 0
shortening), active fibre force F_a and total fibre force F [N]:

    activation heat    A = m (40 r sin(pi u/2) + 133 (1 - r)(1 - cos(pi u/2)))        [W]
    maintenance heat   M = m g(l~) (74 r sin(pi u/2) + 111 (1 - r)(1 - cos(pi u/2)))
                       g: piecewise linear through (0, .5) (.5, .5) (1, 1) (1.5, 0)
    shortening heat    S = -0.25 F v while shortening, 0 while lengthening (Anderson 1999)
    work rate          W = -F_a v (negative work included)
    if A + M + S + W < 0: S -= A + M + S + W           (no negative total power)
    heat H = max(A + M + S, 1 W/kg * m);  E_dot = H + W

The whole body adds the basal rate 1.2 W/kg * body mass. Gross cost of transport
(J/kg/m) = energy / (body mass * distance).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

SPECIFIC_TENSION = 0.25e6      # [N/m^2], OpenSim default
DENSITY = 1059.7               # [kg/m^3]
SLOW_TWITCH = 0.5              # OpenSim default ratio of slow-twitch fibres
BASAL_W_PER_KG = 1.2           # OpenSim basal_coefficient (exponent 1)
_G_X = np.array([0.0, 0.5, 1.0, 1.5, 10.0])
_G_Y = np.array([0.5, 0.5, 1.0, 0.0, 0.0])


def muscle_mass(fmax, lopt):
    """(n,) muscle mass [kg] = F_max / specific tension * density * l_opt."""
    return fmax / SPECIFIC_TENSION * DENSITY * lopt


class EnergyRates(NamedTuple):
    """Per-muscle rates [W], each (n,): total E_dot and its parts."""
    total: jax.Array
    activation: jax.Array
    maintenance: jax.Array
    shortening: jax.Array
    work: jax.Array


def bhargava2004(mass, u, fiber_length, fiber_velocity, active_force, passive_force,
                 slow_twitch=SLOW_TWITCH) -> EnergyRates:
    """Bhargava 2004 rates [W] of muscles of mass ``mass`` [kg] (n,), see the module text:
    excitation ``u``, ``fiber_length`` [l_opt], ``fiber_velocity`` [m/s], forces [N]. (The
    default model needs no activation: only OpenSim's optional force-dependent shortening
    heat uses it.)"""
    r = slow_twitch
    slow = r * jnp.sin(0.5 * jnp.pi * u)
    fast = (1.0 - r) * (1.0 - jnp.cos(0.5 * jnp.pi * u))
    act = mass * (40.0 * slow + 133.0 * fast)
    g = jnp.interp(fiber_length, _G_X, _G_Y)
    maint = mass * g * (74.0 * slow + 111.0 * fast)
    total_force = active_force + passive_force
    v = fiber_velocity + 1e-16
    alpha = jnp.where(v <= 0, 0.25 * total_force, 0.0)
    short = -alpha * v
    work = -active_force * fiber_velocity
    before = act + maint + short + work
    short = jnp.where(before < 0, short - before, short)
    heat = jnp.maximum(act + maint + short, 1.0 * mass)
    return EnergyRates(heat + work, act, maint, short, work)


def basal_rate(body_mass: float) -> float:
    """Basal metabolic rate [W] of the whole body (OpenSim: 1.2 W/kg * mass)."""
    return BASAL_W_PER_KG * float(body_mass)


def wang2012(mass, u, a, fiber_length_norm, fiber_velocity, force, active_force,
             slow_twitch=SLOW_TWITCH):
    """Per-muscle Wang et al. 2012 effort rates [W] as SCONE's ``EffortMeasure`` computes
    them (opensim-org/SCONE ``src/sconelib/scone/measures/EffortMeasure.cpp`` at
    02840feee25d4a243beb3977c35bb144e49b4f64, ``GetWang2012``; its ``e`` adds the basal
    1.51 W/kg * body mass once, not done here)::

        f_a = 40 r sin(pi/2 u) + 133 (1 - r)(1 - cos(pi/2 u))      (u: excitation)
        f_m = 74 r sin(pi/2 a) + 111 (1 - r)(1 - cos(pi/2 a))      (a: activation)
        g(l~) = 0.5 (l~ < 0.5), l~ (< 1), -2 l~ + 3 (< 1.5), 0
        E = m f_a + m g f_m + [v < 0] (0.25 F (-v) + F_act (-v))

    ``fiber_length_norm`` l~ = fibre / l_opt, ``fiber_velocity`` [m/s] (< 0 shortening),
    ``force`` F the muscle (tendon) force and ``active_force`` F_act the active fibre
    force [N], ``mass`` [kg] (:func:`muscle_mass`); arrays broadcast (jnp or np)."""
    xp = jnp if any(isinstance(x, jax.Array) for x in (u, a, fiber_length_norm)) else np
    h = 0.5 * np.pi
    fa = 40.0 * slow_twitch * xp.sin(h * u) + 133.0 * (1 - slow_twitch) * (1 - xp.cos(h * u))
    fm = 74.0 * slow_twitch * xp.sin(h * a) + 111.0 * (1 - slow_twitch) * (1 - xp.cos(h * a))
    l = fiber_length_norm
    g = xp.where(l < 0.5, 0.5, xp.where(l < 1.0, l, xp.where(l < 1.5, -2.0 * l + 3.0, 0.0)))
    short = xp.maximum(-fiber_velocity, 0.0)
    return mass * fa + mass * g * fm + 0.25 * force * short + active_force * short


WANG2012_BASAL_W_PER_KG = 1.51     # SCONE EffortMeasure m_Wang2012BasalEnergy = 1.51 * model mass
