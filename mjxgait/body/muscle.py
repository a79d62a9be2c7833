"""Muscle models: one protocol, two implementations (``rigid``, ``compliant``).

A muscle model turns activation and the muscle-tendon unit (MTU) length into the tension
that pulls on the MTU's tendon path. ``rigid`` is MuJoCo's own muscle actuator (inextensible
tendon; MuJoCo computes its force inside ``mjx.step``), so it has no state here.
``compliant`` is the De Groote et al. 2016 Hill-type muscle with an elastic tendon, with the
curve constants of OpenSim 4.6's ``DeGrooteFregly2016Muscle`` (checked against it in
``tests/test_muscle_opensim.py``), a constant-width pennation model, linear fibre damping,
and the fibre length as state, integrated by backward Euler:

    F_T(l_T / l_s) = cos(alpha) * (a f_L(l~) f_V(v~) + f_PE(l~) + beta v~)       (equilibrium)
    l_T = l_MT - l cos(alpha),  l sin(alpha) = l_opt sin(alpha_0),  v = (l - l_prev) / dt

with l~ = l / l_opt, v~ = v / (v_max l_opt). The residual is monotone in l for the
stiff tendon, so a fixed number of Newton iterations from the previous length converges at
the 1-ms step for every activation including 0 (``tests/test_muscle.py``). Its tension
reaches MuJoCo through a force actuator on the same tendon (:mod:`mjxgait.body.model`).

Adding a muscle model: one module with a class like :class:`Compliant` (``external``,
``init``, ``step``, ``output``) and one line in :data:`MUSCLE_MODELS`, by location
(``"mine": "mjxgait.body.muscle_mine:Mine"``; ``docs/extending.md``). ``muscle.model``
accepts the new name at once (the config reads this dict's keys from the source).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.core.resolve import resolve

# --- De Groote et al. 2016 curves, constants as in OpenSim 4.6 DeGrooteFregly2016Muscle ----
# (b11 raised from the paper's 0.8145 so that f_L(1) = 1, as OpenSim does)
_B = np.array([[0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465],
               [0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188],
               [0.1, 1.0, 0.353553390593274, 0.0]])          # (3 Gaussians, b1..b4)
_D1, _D2, _D3, _D4 = -0.3211346127989808, -8.149, -0.374, 0.8825327733249912
_KPE, _LMIN = 4.0, 0.2                  # passive curve exponent, length of zero passive force
_C1, _C2, _C3 = 0.2, 1.0, 0.2           # tendon curve (OpenSim: passes through (1, 0))


def active_force_length(lm):
    """f_L(l~): sum of three Gaussian-like curves (De Groote 2016 suppl. Eq. S1); 1 at l~ = 1."""
    out = 0.0
    for b1, b2, b3, b4 in _B:
        out = out + b1 * jnp.exp(-0.5 * (lm - b2) ** 2 / (b3 + b4 * lm) ** 2)
    return out


def passive_force_length(lm, strain_at_one: float = 0.6):
    """f_PE(l~) = (exp(k (l~-1)/e0) - offset) / (exp(k) - offset): 0 at l~ = 0.2, 1 at 1 + e0."""
    off = np.exp(_KPE * (_LMIN - 1.0) / strain_at_one)
    return (jnp.exp(_KPE * (lm - 1.0) / strain_at_one) - off) / (np.exp(_KPE) - off)


def force_velocity(vm):
    """f_V(v~) = d1 log(d2 v~ + d3 + sqrt((d2 v~ + d3)^2 + 1)) + d4; 0 at -1, 1 at 0, 1.79 at 1."""
    x = _D2 * vm + _D3
    return _D1 * jnp.log(x + jnp.sqrt(x * x + 1.0)) + _D4


def tendon_force_length(lt, strain_at_one=0.049):
    """f_T(l_T/l_s) = c1 exp(k_T (l~_T - c2)) - c3, k_T = ln((1 + c3)/c1) / strain_at_one."""
    kt = np.log((1.0 + _C3) / _C1) / strain_at_one
    return _C1 * jnp.exp(kt * (lt - _C2)) - _C3


# --- per-muscle parameters --------------------------------------------------------------
class MuscleParams(NamedTuple):
    """Per-muscle constants, each (n,): F_max [N], l_opt, l_slack [m], pennation at l_opt
    alpha_0 [rad], v_max [l_opt/s], tendon strain at F_max [-], fibre damping beta [-]."""
    fmax: jax.Array
    lopt: jax.Array
    lslack: jax.Array
    alpha0: jax.Array
    vmax: jax.Array
    tendon_strain: jax.Array
    damping: jax.Array


class MuscleOut(NamedTuple):
    """What a step gives, each (n,): tendon force [N] (>= 0 applied), fibre length l~ [l_opt],
    fibre velocity [m/s] (< 0 shortening), active fibre force a f_L f_V F_max [N], passive
    (elastic + damping) fibre force [N], active force-length multiplier f_L [-]."""
    tendon_force: jax.Array
    fiber_length: jax.Array
    fiber_velocity: jax.Array
    active_force: jax.Array
    passive_force: jax.Array
    fl: jax.Array


def _geometry(p: MuscleParams, lm, lmt):
    """cos(alpha) and normalised tendon length of fibre length ``lm`` [m]."""
    w = p.lopt * jnp.sin(p.alpha0)
    lm = jnp.maximum(lm, 1.01 * w + 1e-6)
    cos = jnp.sqrt(1.0 - (w / lm) ** 2)
    return cos, (lmt - lm * cos) / p.lslack


def _forces(p: MuscleParams, lm, vm, lmt, a):
    """Tendon force F_T and fibre force along the tendon (both / F_max) and the parts."""
    cos, lt = _geometry(p, lm, lmt)
    lmn, vmn = lm / p.lopt, vm / (p.vmax * p.lopt)
    fl = active_force_length(lmn)
    act = a * fl * force_velocity(vmn)
    pas = passive_force_length(lmn) + p.damping * vmn
    return tendon_force_length(lt, p.tendon_strain), cos * (act + pas), (act, pas, fl, lmn)


class Rigid:
    """MuJoCo's muscle actuator (rigid tendon): the force is computed inside ``mjx.step``;
    no state and nothing to step here (``tests/test_muscle.py``: bit-identical rollout)."""

    name = "rigid"
    external = False


class Compliant:
    """De Groote 2016 muscle with an elastic tendon; state: fibre length [m], (n,).

    ``newton``: Newton iterations per step (fixed, so the step is jittable and
    differentiable); ``max_dl``: largest length change per iteration [l_opt]."""

    name = "compliant"
    external = True

    def __init__(self, newton: int = 4, max_dl: float = 0.05):
        self.newton = int(newton)
        self.max_dl = float(max_dl)

    def _solve(self, p, l0, lmt, a, dt, iters):
        def resid(l):
            vm = (l - l0) / dt if dt > 0 else jnp.zeros_like(l)
            ft, ff, _ = _forces(p, l, vm, lmt, a)
            return ft - ff

        def newton(_, l):
            r, dr = jax.jvp(resid, (l,), (jnp.ones_like(l),))   # elementwise: d r_i / d l_i
            dr = jnp.where(jnp.abs(dr) > 1e-9, dr, -1e-9)      # r decreases with l
            step = jnp.clip(-r / dr, -self.max_dl * p.lopt, self.max_dl * p.lopt)
            return l + step

        return jax.lax.fori_loop(0, iters, newton, l0)

    def init(self, p: MuscleParams, lmt, a) -> jax.Array:
        """Static equilibrium (v = 0) at MTU length ``lmt`` [m] and activation ``a``: (n,) [m].
        Starts from the rigid-tendon guess l cos(alpha) = l_MT - l_slack."""
        guess = jnp.sqrt(jnp.maximum(lmt - p.lslack, 0.3 * p.lopt) ** 2 + (p.lopt * jnp.sin(p.alpha0)) ** 2)
        return self._solve(p, guess, lmt, a, 0.0, 60)

    def step(self, p: MuscleParams, lm, lmt, a, dt: float):
        """One backward-Euler step over ``dt`` [s] from fibre length ``lm`` [m] at the new MTU
        length ``lmt`` [m] and activation ``a``: ``(lm_new, MuscleOut)``."""
        l1 = self._solve(p, lm, lmt, a, dt, self.newton)
        return l1, self.output(p, l1, (l1 - lm) / dt, lmt, a)

    def output(self, p: MuscleParams, lm, vm, lmt, a) -> MuscleOut:
        """:class:`MuscleOut` at fibre length ``lm`` [m] and velocity ``vm`` [m/s]."""
        ft, _, (act, pas, fl, lmn) = _forces(p, lm, vm, lmt, a)
        return MuscleOut(ft * p.fmax, lmn, vm, act * p.fmax, pas * p.fmax, fl)


#: name -> model class, or its location ``"package.module:Class"`` (:func:`~mjxgait.core.resolve.resolve`)
MUSCLE_MODELS: dict[str, type | str] = {
    "rigid": Rigid,
    "compliant": Compliant,
}


def make_muscle_model(name: str, **options):
    """The muscle model registered as ``name`` (:data:`MUSCLE_MODELS`)."""
    if name not in MUSCLE_MODELS:
        raise ValueError(f"unknown muscle model {name!r}; known: {sorted(MUSCLE_MODELS)}")
    return resolve(MUSCLE_MODELS[name])(**options)
