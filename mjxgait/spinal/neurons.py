"""Neuron models of the spinal network (thesis §2.3): rhythm-generator (RG) half-centre
pairs, sigmoid sensory (SN), pattern-formation (PF) and motoneurons (MN).

All functions are pure JAX, float32, jit/vmap safe and broadcast over leading axes, so one
call integrates every CPG of a network at once. Half-centre axis convention: the last axis
of every RG array has size 2, index 0 = flexor (F), 1 = extensor (E).

Rhythm generators
-----------------
* :func:`rg_vdp_deriv` — Eq. 2.7: Van der Pol form of the Rowat–Selverston neuron (Eq. 2.4)
  with Hebbian learning of sigma_s, linear inhibition ``-W_o V_other``; output is V.
* :func:`rg_deriv` — Eq. 2.8: adds amplitude learning of A_f, adaptation of epsilon,
  sigmoid-gated inhibition W_i between half-centres and contralateral W_c inhibition of
  flexor half-centres only; output is y.

State (:class:`RGState`, every field (..., 2)): V, y, dsig (the Hebbian offset of sigma_s:
sigma_s = sigma_s_MLR(t) + dsig, so an MLR schedule sets sigma_s directly, as in §5.1/§5.2,
while the learning rule adds to it), A_f, eps.

Integrator: classical RK4 at the control tick (:func:`rk4`); its accuracy at 5 and 10 ms
against 1 ms, and Euler's, are in ``docs/design-notes.md``.

Frequency law (§5.1, Eq. 5.1 sigma_s = 198.5 f^2 + 3.5, [0.1; 2] Hz): Eq. 2.7 reproduces
it with the constants of §2.3.2 (sigma_f 3, W_o 0.2; tau_m 0.5, tau_s 10, A_f 1 as in §5.1),
not with the sigma_f 30, W_o 0.1 printed in §5.1; the single-joint architecture uses the
former (:mod:`mjxgait.spinal.network`). Measurements: ``docs/design-notes.md``.

Coupling terms of Eq. 2.8 (``coupling``):
  ``"literal"``: the printed ``-W_i y_self / (1 + exp(-rho_i y_other))`` (and the same with
  W_c, rho_c for the contralateral flexor);
  ``"gated_v"`` (default): ``-W_i V_other * 2 / (1 + exp(-rho_i y_other))`` (likewise with
  W_c), which keeps the sigmoid gate of Eq. 2.8 and reduces to Eq. 2.7's ``-W_o V_other``
  for rho -> 0. The printed form is phase-neutral and lets W_c detune the flexor; why and
  what was measured: ``docs/design-notes.md``.

NaN guards: square roots take ``max(eps, .)``, ``|r| = sqrt(V^2 + y^2 + eps)``,
``A_f >= A_F_MIN`` in every division and after every step; eps is clipped to [0, 10]
(the eps rule of Eq. 2.8 has an unstable fixed point at -1/|i_inj| and diverges in finite
time below it), the Hebbian offset to +-500; slopes alpha >= 1e-3.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from mjxgait.core.types import Sensors

_S = TypeVar("_S")     # an ODE state pytree (RGState, or any pytree of arrays)

ALPHA0 = 6.0          # Eq. 2.9 substitution theta = alpha0 / alpha + theta0 (§2.3.3.1)
A_F_MIN = 0.1         # floor of the learned amplitude A_f (division and stiffness guard)
EPS_MAX = 10.0        # epsilon (i_inj gain) is kept in [0, EPS_MAX]
DSIG_MAX = 500.0      # |Hebbian offset of sigma_s| bound
_EPS = 1e-6


class RGState(NamedTuple):
    """Half-centre pair state; every field (..., 2) with [..., 0] = flexor, [..., 1] = extensor."""

    V: jax.Array       # membrane potential
    y: jax.Array       # slow current (= dV/dt of the uncoupled neuron); output of Eq. 2.8
    dsig: jax.Array    # Hebbian offset of sigma_s (Eq. 2.7/2.8, third line)
    A_f: jax.Array     # amplitude parameter, learned in Eq. 2.8 (fixed in Eq. 2.7)
    eps: jax.Array     # i_inj gain, adapted in Eq. 2.8 (fixed in Eq. 2.7)


class RGParams(NamedTuple):
    """RG constants; each a scalar or an array broadcastable to (...,) (one per CPG).

    Eq. 2.7 uses tau_m, tau_s, sigma_f, W_o; Eq. 2.8 uses the rest (W_o ignored).
    """

    tau_m: jax.Array
    tau_s: jax.Array
    sigma_f: jax.Array
    W_o: jax.Array = 0.0       # Eq. 2.7 linear inhibition between half-centres
    W_i: jax.Array = 0.0       # Eq. 2.8 sigmoid-gated inhibition between half-centres
    W_c: jax.Array = 0.0       # Eq. 2.8 contralateral inhibition (flexor only)
    rho_i: jax.Array = 0.1
    rho_c: jax.Array = 0.1
    mu: jax.Array = 0.0        # amplitude learning step
    nu: jax.Array = 20.0       # amplitude learning scale
    lam: jax.Array = 0.0       # epsilon adaptation step
    xi: jax.Array = 1.0        # epsilon adaptation tanh gain


_SIGN = np.array([1.0, -1.0], np.float32)    # +i_inj to F, -i_inj to E (Eq. 2.7 note); numpy: no backend init at import


def _slow_current(V: jax.Array, y: jax.Array, A_f: jax.Array, sigma_s: jax.Array, p: RGParams) -> jax.Array:
    """dy/dt shared by Eq. 2.7 and 2.8 (second line): Van der Pol form of Eq. 2.4.
    V, y, A_f, sigma_s (..., 2); p broadcast to (...,) -> (..., 2)."""
    A = jnp.maximum(A_f, A_F_MIN)
    tm, ts, sf = p.tau_m[..., None], p.tau_s[..., None], p.sigma_f[..., None]
    th = jnp.tanh(sf * V / A)
    return (y / tm * (sf - tm / ts - 1.0 - sf * th ** 2)
            - (1.0 + sigma_s) / (ts * tm) * V + A / (ts * tm) * th)


def _bcast(p: RGParams, shape: tuple[int, ...]) -> RGParams:
    """Every constant as a float32 array of ``shape`` (the CPG axes, (...,))."""
    return RGParams(*(jnp.broadcast_to(jnp.asarray(v, jnp.float32), shape) for v in p))


def rg_vdp_deriv(s: RGState, p: RGParams, sigma_s: jax.Array, i_inj: jax.Array,
                 learn: bool = True) -> RGState:
    """Eq. 2.7 time derivative. ``sigma_s``: (...,) MLR value; ``i_inj``: (...,) injected
    current (the flexor gets +i_inj, the extensor -i_inj). Returns d/dt of every field
    (..., 2) [1/s]; A_f and eps are constant in Eq. 2.7 (zero derivative). Output neuron
    value: V."""
    p = _bcast(p, s.V.shape[:-1])
    sig = sigma_s[..., None] + s.dsig
    inj = s.eps * _SIGN * i_inj[..., None]                         # +-eps*i_inj
    V_other = s.V[..., ::-1]
    dV = s.y + inj - p.W_o[..., None] * V_other
    dy = _slow_current(s.V, s.y, s.A_f, sig, p)
    tmts = (p.tau_m * p.tau_s)[..., None]
    r = jnp.sqrt(s.V ** 2 + s.y ** 2 + _EPS)
    dsig = 2.0 * inj * jnp.sqrt(jnp.maximum(tmts * (1.0 + sig), _EPS)) * s.y / r
    z = jnp.zeros_like(s.V)
    return RGState(dV, dy, dsig if learn else z, z, z)


def rg_deriv(s: RGState, p: RGParams, sigma_s: jax.Array, i_inj: jax.Array, y_contra: jax.Array,
             V_contra: jax.Array | None = None, learn: bool = True, coupling: str = "gated_v") -> RGState:
    """Eq. 2.8 time derivative (both half-centres; the extensor follows Eq. 2.7's signs).

    Args:
      s: state, fields (..., 2).
      p: constants broadcastable to (...,).
      sigma_s: (...,) MLR sigma_s (Hebbian offset s.dsig is added).
      i_inj: (...,) injected current; flexor +i_inj, extensor -i_inj.
      y_contra: (...,) output y of the contralateral *flexor* half-centre (W_c term, flexor
        only; pass zeros with W_c = 0 where there is no contralateral partner).
      V_contra: (...,) potential V of the contralateral flexor (used by "gated_v").
      learn: static; False freezes sigma_s, A_f and eps (constant-parameter runs).
      coupling: static; "gated_v" (default) or "literal" (see module docstring).
    Returns d/dt of every field, (..., 2) [1/s]. Output neuron value: y.
    """
    p = _bcast(p, s.V.shape[:-1])
    V_contra = jnp.zeros_like(y_contra) if V_contra is None else V_contra
    sig = sigma_s[..., None] + s.dsig
    i_hc = _SIGN * i_inj[..., None]                                # i_injF, i_injE
    inj = s.eps * i_hc
    y_other = s.y[..., ::-1]
    gate_i = jax.nn.sigmoid(p.rho_i[..., None] * y_other)          # 1/(1+e^{-rho_i y_other})
    gate_c = jax.nn.sigmoid(p.rho_c * y_contra)                    # (...,)
    if coupling == "literal":       # Eq. 2.8 as printed: own y, gated by the other's y
        inh_i = p.W_i[..., None] * s.y * gate_i
        inh_c = p.W_c * gate_c * s.y[..., 0]
    elif coupling == "gated_v":     # our reading (default), see module docstring
        inh_i = p.W_i[..., None] * s.V[..., ::-1] * 2.0 * gate_i
        inh_c = p.W_c * V_contra * 2.0 * gate_c
    else:
        raise ValueError(f"unknown coupling {coupling!r}")
    contra = jnp.stack([inh_c, jnp.zeros_like(inh_c)], -1)         # flexor only
    dV = s.y + inj - inh_i - contra
    dy = _slow_current(s.V, s.y, s.A_f, sig, p)
    sf = p.sigma_f[..., None]
    tmts = (p.tau_m * p.tau_s)[..., None]
    r = jnp.sqrt(s.V ** 2 + s.y ** 2 + _EPS)
    dsig = 2.0 * inj * jnp.sqrt(jnp.maximum(tmts * (1.0 + sig - sf), _EPS)) * s.y / r
    A = jnp.maximum(s.A_f, A_F_MIN)
    dA = -p.mu[..., None] * ((p.nu[..., None] * sf * s.V / A) ** 2 - i_hc ** 2)
    deps = p.lam[..., None] * jnp.tanh(p.xi[..., None] * i_hc) * (1.0 - s.eps ** 2 * i_hc ** 2)
    if not learn:
        z = jnp.zeros_like(s.V)
        dsig, dA, deps = z, z, z
    return RGState(dV, dy, dsig, dA, deps)


def rk4(f: Callable[[_S, ArrayLike], _S], s: _S, t: ArrayLike, dt: float) -> _S:
    """One classical Runge–Kutta step of ``ds/dt = f(s, t)`` for a pytree state ``s``
    (t, dt [s]); an :class:`RGState` is clamped to its guarded ranges afterwards."""
    add = lambda a, b, c: jax.tree_util.tree_map(lambda x, y: x + c * y, a, b)
    k1 = f(s, t)
    k2 = f(add(s, k1, dt / 2), t + dt / 2)
    k3 = f(add(s, k2, dt / 2), t + dt / 2)
    k4 = f(add(s, k3, dt), t + dt)
    out = jax.tree_util.tree_map(lambda x, a, b, c, d: x + dt / 6 * (a + 2 * b + 2 * c + d),
                                 s, k1, k2, k3, k4)
    if isinstance(out, RGState):   # keep learned quantities in their meaningful ranges
        out = out._replace(A_f=jnp.maximum(out.A_f, A_F_MIN), eps=jnp.clip(out.eps, 0.0, EPS_MAX),
                           dsig=jnp.clip(out.dsig, -DSIG_MAX, DSIG_MAX))
    return out


def sn(phi: ArrayLike, alpha: ArrayLike, theta0: ArrayLike, alpha0: float = ALPHA0) -> jax.Array:
    """Sensory neuron, Eq. 2.9 with theta = alpha0/alpha + theta0 (§2.3.3.1, Fig. 2.4).

    SN = 1 / (1 + exp(alpha (theta - phi))): ~0 below theta0, rises with slope alpha.
    Broadcasts ``phi`` (the sensed value, in its own unit), ``alpha`` and ``theta0``; output
    in (0, 1), their broadcast shape.
    """
    a = jnp.maximum(alpha, 1e-3)
    return jax.nn.sigmoid(a * (phi - (alpha0 / a + theta0)))


def exteroceptors(sensors: Sensors, fall_alpha: ArrayLike, fall_theta0: ArrayLike, ground_alpha: ArrayLike,
                  ground_theta0: ArrayLike, k_dt: ArrayLike) -> dict[str, jax.Array]:
    """Exteroceptive sensory neurons (§3.4.2.5, Eq. 2.9 via :func:`sn`), shared by the CPG
    networks and the reflex controller.

    Fall SNs of the vestibular signal phi = trunk_angle + k_dt * trunk_angvel [rad] (trunk
    lean forward-positive, ``k_dt`` [s] the derivative gain K_dt): ``FF = SN(phi)`` (falling
    forward), ``FB = SN(-phi)``, shape () (one trunk); ground SNs of the toe / heel vertical
    force [body weights]: ``GF``, ``GB``, shape (2,) [right, left]. ``fall_*``: SNF slope
    [1/rad] and onset [rad]; ``ground_*``: SNG slope [1/BW] and onset [BW].
    """
    phi = sensors.trunk_angle + k_dt * sensors.trunk_angvel
    return {"FF": sn(phi, fall_alpha, fall_theta0), "FB": sn(-phi, fall_alpha, fall_theta0),
            "GF": sn(sensors.grf_toe, ground_alpha, ground_theta0),
            "GB": sn(sensors.grf_heel, ground_alpha, ground_theta0)}


def pf(rg: ArrayLike, w_rg: ArrayLike, inputs: ArrayLike, weights: ArrayLike, n_inputs: int, alpha: ArrayLike,
       theta: ArrayLike, alpha_mlr: ArrayLike, theta_mlr: ArrayLike) -> jax.Array:
    """Pattern-formation neuron, Eq. 2.10.

    I = (W_RG->PF * RG + sum_j W_j S_j) / (n + 1);  PF = 1 / (1 + exp(a (theta + theta_MLR - I)))
    with slope a = alpha * alpha_MLR (our reading: the PF's own slope, Table B.1 ``PF alpha``,
    scaled by the descending gain alpha_MLR = 1 by default). ``inputs``/``weights``: (..., n)
    signed contributions (an inhibitory link has a negative sign folded into its weight);
    ``n_inputs`` is the structural n of the average (static). ``rg`` and the constants
    broadcast against ``inputs.shape[:-1]`` = (...,); output (...,) in (0, 1).
    """
    tot = w_rg * rg + jnp.sum(weights * inputs, axis=-1)
    I = tot / (n_inputs + 1.0)
    a = jnp.maximum(alpha * alpha_mlr, 1e-3)
    return jax.nn.sigmoid(a * (I - theta - theta_mlr))


def mn(pf_out: ArrayLike, w_pf: ArrayLike, inputs: ArrayLike, weights: ArrayLike, n_inputs: int,
       alpha: ArrayLike, theta: ArrayLike) -> jax.Array:
    """Motoneuron, Eq. 2.11: I = (W_PF->MN PF + sum W_j S_j)/(n + 1), MN = sigmoid(alpha (I - theta)).
    The sigmoid keeps the output in [0, 1] (the range the muscles accept, App. A).
    ``inputs``/``weights`` (..., n) as in :func:`pf`; output (...,)."""
    tot = w_pf * pf_out + jnp.sum(weights * inputs, axis=-1)
    I = tot / (n_inputs + 1.0)
    return jax.nn.sigmoid(jnp.maximum(alpha, 1e-3) * (I - theta))


def eq51_frequency(sigma_s: float) -> float:
    """RG frequency [Hz] of the single-joint law Eq. 5.1, sigma_s = 198.5 f^2 + 3.5, solved
    for f (NaN below sigma_s = 3.5)."""
    s = float(sigma_s)
    return math.sqrt((s - 3.5) / 198.5) if s >= 3.5 else float("nan")
