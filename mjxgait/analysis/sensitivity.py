"""Derivatives of gait measures with respect to controller parameters, with error bars
(mjxgait issue 16, item 3): the estimator core of ``python -m mjxgait.sensitivity``.

Pure numerics, no I/O. The problem is a batched measure function
``f(theta (B, n)) -> (B, M)`` (jax-traceable; parameters in their own units) at a point
``theta0 (n,)``, the derivative taken w.r.t. the parameters ``wrt`` (D indices), each with
a scale ``scale (n,)`` (the parameter's range, upper - lower). Perturbations are drawn in
normalised units u_i = theta_i / scale_i, so one smoothing width ``sigma`` (a fraction of
each range) fits every parameter. Every estimator returns S independent estimates
(``seeds``) of the (D, M) Jacobian in measure units per parameter unit; the error bar is
their spread (:class:`Sensitivity`: mean, std, standard error std / sqrt(S)).

Estimators:

* ``fwd`` (:func:`fwd_sensitivity`): forward mode. For every seed s an antithetic pair of
  points u0 +- sigma eta_s (eta_s ~ N(0, I_D)) and the exact Jacobian column of every
  parameter at both, one ``jax.jvp`` per (point, parameter); the seed's estimate is the
  pair's mean (the first-order term of the Jacobian's change cancels, so the seeds scatter
  by O(sigma^2) about the smoothed gradient instead of O(sigma)). The mean over seeds is a
  Monte-Carlo estimate of the gradient of the Gaussian-smoothed measure
  E f(u0 + sigma eta) (for a differentiable f; Nesterov & Spokoiny 2017, "Random gradient-free
  minimization of convex functions", Found. Comput. Math. 17:527); ``sigma = 0`` is the plain derivative (all seeds equal, zero
  spread; computed once). Cost: (2 S + 1) D jvps (about 2-4 rollouts each; the extra D give
  the unsmoothed derivative at theta0), D when sigma = 0. Exact where the rollout is smooth;
  through ground contact the tangent explodes (``choose_estimator``).
* ``es`` (:func:`es_sensitivity`): antithetic Gaussian smoothing, zeroth order
  (Salimans et al. 2017, arXiv:1703.03864; Nesterov & Spokoiny 2017):
  g_u = 1 / (2 sigma N) sum_k [f(u0 + sigma eps_k) - f(u0 - sigma eps_k)] eps_k,
  eps_k ~ N(0, I_D), N ``pairs`` per seed: an unbiased estimate of the gradient of the
  smoothed measure that never differentiates the physics, so contact discontinuities
  only add variance. Cost: 2 N S rollouts. Its per-component variance is about
  (|grad_u f|^2 + g_i^2) / N: many parameters need many pairs (the error bar shows it).

A pair or point whose measure is not finite (a failed rollout, a measure without strides)
is left out of that measure's estimate; ``n_ok`` counts the seeds that gave one.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np
from jax.typing import ArrayLike

ESTIMATORS = ("fwd", "es")
DEFAULT_SIGMA = {"fwd": 0.005, "es": 0.02}       # fraction of each parameter's range
CONTACT_THRESHOLD_BW = 0.05                        # [BW] a foot carrying more is in contact


class Sensitivity(NamedTuple):
    """S seed estimates of d measure / d parameter and their statistics.

    per_seed (S, D, M) [measure unit / parameter unit], NaN where a seed gave none;
    mean, std (ddof 1 over the seeds): (D, M); se: standard error of the mean (D, M), for
    ``fwd`` std / sqrt(n_ok), for ``es`` from the spread of all S N pair terms (a
    steadier estimate than S seeds give); dof (D, M): its degrees of freedom (n_ok - 1,
    resp. valid pairs - 1) for a Student-t test (:func:`significant`); n_ok (D, M) int;
    value (M,): the measures at theta0; at_point (D, M): the unsmoothed forward-mode
    derivative at theta0 (``fwd``; NaN for ``es``); extra (E, M): the measures at the
    caller's ``extra_points`` (e.g. finite-difference points; (0, M) without);
    estimator: "fwd" | "es"; sigma: smoothing width [fraction of range]; pairs: ES pairs
    per seed (0 for fwd); evaluations: rollouts (es) or jvps (fwd), extra points included."""

    per_seed: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    se: np.ndarray
    dof: np.ndarray
    n_ok: np.ndarray
    value: np.ndarray
    at_point: np.ndarray
    extra: np.ndarray
    estimator: str
    sigma: float
    pairs: int
    evaluations: int


def seed_statistics(per_seed: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(S, D, M) estimates -> mean, std (ddof 1), se, n_ok over the finite seeds (NaN where
    fewer than one / two seeds are finite)."""
    x = np.asarray(per_seed, np.float64)
    ok = np.isfinite(x)
    n = ok.sum(0)
    xs = np.where(ok, x, 0.0)
    mean = np.where(n > 0, xs.sum(0) / np.maximum(n, 1), np.nan)
    var = np.where(ok, (x - mean) ** 2, 0.0).sum(0) / np.maximum(n - 1, 1)
    std = np.where(n > 1, np.sqrt(var), np.nan)
    return mean, std, std / np.sqrt(np.maximum(n, 1)), n.astype(np.int64)


def map_batched(fn: Callable, X: ArrayLike, batch: int, *rest: ArrayLike) -> Any:
    """``fn`` over the rows of ``X`` (and of each array in ``rest``) ``batch`` at a time, the
    last chunk padded with copies of the last row; rows joined (numpy). A host loop, unlike
    :func:`mjxgait.core.batching.map_chunked` (one traced call): every call has the shape
    (batch, n) whatever the number of rows, so the nominal point, the ES points and the
    finite-difference points of a run share one compiled program."""
    X = np.asarray(X)
    n = X.shape[0]
    k = -(-n // batch) * batch
    pad = lambda A: np.concatenate([A, np.repeat(A[-1:], k - n, 0)]) if k > n else A  # noqa: E731
    Xp, Rp = pad(X), [pad(np.asarray(r)) for r in rest]
    outs = [fn(Xp[i:i + batch], *(r[i:i + batch] for r in Rp)) for i in range(0, k, batch)]
    return jax.tree_util.tree_map(lambda *a: np.concatenate([np.asarray(x) for x in a])[:n], *outs)


def _check(theta0: ArrayLike, scale: ArrayLike, wrt: ArrayLike, sigma: float, seeds: int,
           extra_points: ArrayLike | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    theta0, scale = np.asarray(theta0, np.float32), np.asarray(scale, np.float32)
    wrt = np.asarray(wrt, np.int64)
    if theta0.ndim != 1 or scale.shape != theta0.shape:
        raise ValueError(f"theta0 {theta0.shape} and scale {scale.shape} must be equal 1-D shapes")
    if wrt.ndim != 1 or len(wrt) == 0 or wrt.min() < 0 or wrt.max() >= len(theta0):
        raise ValueError(f"wrt must hold 1..{len(theta0)} indices into theta0")
    if not np.all(scale[wrt] > 0):
        raise ValueError("every differentiated parameter needs a positive scale (range)")
    if not (np.isfinite(sigma) and sigma >= 0) or int(seeds) < 1:
        raise ValueError(f"need sigma >= 0 and seeds >= 1, got {sigma}, {seeds}")
    E = np.zeros((0, len(theta0)), np.float32) if extra_points is None else \
        np.asarray(extra_points, np.float32).reshape(-1, len(theta0))
    return theta0, scale, wrt, E


def _make(per_seed: ArrayLike, value: ArrayLike, at_point: ArrayLike, extra: ArrayLike, estimator: str,
          sigma: float, pairs: int, evaluations: int, se: ArrayLike | None = None,
          dof: ArrayLike | None = None) -> Sensitivity:
    mean, std, se_seeds, n = seed_statistics(per_seed)
    f64 = lambda a: np.asarray(a, np.float64)  # noqa: E731
    se = se_seeds if se is None else f64(se)
    dof = np.maximum(n - 1, 0) if dof is None else np.asarray(dof, np.int64)
    return Sensitivity(f64(per_seed), mean, std, se, dof, n, f64(value), f64(at_point), f64(extra),
                       estimator, float(sigma), int(pairs), int(evaluations))


def significant(mean: ArrayLike, se: ArrayLike, dof: ArrayLike, level: float = 0.95) -> np.ndarray:
    """(D, M) bool: |mean| > t_{(1 + level) / 2, dof} se (two-sided Student-t test of
    "the derivative is 0" at ``level``); False where anything is NaN or dof < 1, and for an
    exact 0 (e.g. a measure the parameter cannot reach: 0 +- 0)."""
    from scipy.stats import t as student_t
    mean, se, dof = np.asarray(mean, np.float64), np.asarray(se, np.float64), np.asarray(dof)
    q = student_t.ppf(0.5 + level / 2, np.maximum(dof, 1))
    ok = np.isfinite(mean) & np.isfinite(se) & (dof >= 1)
    return ok & (np.abs(np.where(ok, mean, 0.0)) > q * np.where(ok, se, np.inf))


def jvp_program(f: Callable) -> Callable:
    """Jitted ``(P (R, n), V (R, n)) -> (f values (R, M), tangents (R, M))``: one
    ``jax.jvp`` of ``f`` per row (point P_r, tangent V_r), vmapped."""
    def one(th, v):
        return jax.jvp(lambda t: f(t[None])[0], (th,), (v,))
    return jax.jit(jax.vmap(one))


def fwd_sensitivity(f: Callable, theta0: ArrayLike, scale: ArrayLike, wrt: ArrayLike, *,
                    sigma: float = DEFAULT_SIGMA["fwd"], seeds: int = 4, key: jax.Array | None = None,
                    batch: int = 8, extra_points: ArrayLike | None = None) -> Sensitivity:
    """Forward-mode derivative of the (Gaussian-smoothed) measures, module doc.

    f: ``theta (B, n) -> (B, M)``, traceable; theta0 (n,) and scale (n,) [parameter units];
    wrt (D,) indices; sigma: smoothing width [fraction of range] (0: the plain derivative);
    seeds: S points; key: PRNG key; batch: jvps per compiled call; extra_points (E, n):
    points whose measures are wanted too (evaluated by the same program, one compile).
    per_seed (S, D, M) = df / dtheta_wrt at each point [measure unit / parameter unit]."""
    theta0, scale, wrt, E = _check(theta0, scale, wrt, sigma, seeds, extra_points)
    key = jax.random.PRNGKey(0) if key is None else key
    S, D, n = int(seeds), len(wrt), len(theta0)
    eta = np.asarray(jax.random.normal(key, (S, D)), np.float32)
    centre = sigma > 0                                             # else every point is theta0
    K = 2 if centre else 1                                         # antithetic pair per seed
    S_run = S if centre else 1                                     # sigma = 0: one exact Jacobian
    pts = np.repeat(theta0[None], S_run * K, 0).reshape(S_run, K, -1)
    if centre:
        pts[:, 0, wrt] += sigma * scale[wrt] * eta
        pts[:, 1, wrt] -= sigma * scale[wrt] * eta
    basis = np.eye(n, dtype=np.float32)[wrt]                       # unit tangent per parameter
    c = D if centre else 0
    R = S_run * K * D
    P = np.concatenate([np.repeat(theta0[None], c, 0), np.repeat(pts.reshape(S_run * K, -1), D, 0), E])
    V = np.concatenate([basis[:c], np.tile(basis, (S_run * K, 1)), np.zeros((len(E), n), np.float32)])
    val, tan = map_batched(jvp_program(f), P, min(int(batch), len(P)), V)   # (rows, M) each
    per_seed = tan[c:c + R].reshape(S_run, K, D, -1).mean(1)
    at_point = tan[:D] if centre else per_seed[0]
    per_seed = per_seed if centre else np.repeat(per_seed, S, 0)
    return _make(per_seed, val[0], at_point, val[c + R:], "fwd", sigma, 0, len(P))


def es_sensitivity(f: Callable, theta0: ArrayLike, scale: ArrayLike, wrt: ArrayLike, *,
                   sigma: float = DEFAULT_SIGMA["es"], pairs: int = 16, seeds: int = 4,
                   key: jax.Array | None = None, batch: int = 32, extra_points: ArrayLike | None = None,
                   value: ArrayLike | None = None) -> Sensitivity:
    """Antithetic ES estimate of the smoothed measures' gradient, module doc.

    f: ``theta (B, n) -> (B, M)``, called as given (pass it jitted; no derivative needed);
    sigma > 0 [fraction of range]; pairs: N antithetic pairs per seed; seeds: S
    independent estimates; batch: rollouts per call; extra_points (E, n): evaluated in the
    same calls; value (M,): f(theta0) if already known (else theta0 is evaluated too).
    per_seed (S, D, M) [measure unit / parameter unit]."""
    theta0, scale, wrt, E = _check(theta0, scale, wrt, sigma, seeds, extra_points)
    if not sigma > 0 or int(pairs) < 1:
        raise ValueError(f"es needs sigma > 0 and pairs >= 1, got {sigma}, {pairs}")
    key = jax.random.PRNGKey(0) if key is None else key
    S, N, D = int(seeds), int(pairs), len(wrt)
    eps = np.asarray(jax.random.normal(key, (S, N, D)), np.float32)
    step = np.zeros((S, N, len(theta0)), np.float32)
    step[..., wrt] = sigma * scale[wrt] * eps
    head = [theta0[None]] if value is None else []
    X = np.concatenate(head + [E, (theta0 + step).reshape(S * N, -1), (theta0 - step).reshape(S * N, -1)])
    Y = map_batched(f, X, min(int(batch), len(X)))
    h = len(head)
    value = Y[0] if value is None else np.asarray(value)
    extra, Y = Y[h:h + len(E)], Y[h + len(E):]
    d = (Y[:S * N] - Y[S * N:]).reshape(S, N, -1)                  # f(+) - f(-)
    ok = np.isfinite(d)
    n_ok = ok.sum(1)                                               # (S, M)
    terms = np.where(ok, d, 0.0)[:, :, None, :] * eps[..., None] / (2 * sigma)   # (S, N, D, M)
    g_u = terms.sum(1) / np.maximum(n_ok, 1)[:, None, :]
    g_u = np.where((n_ok > 0)[:, None, :], g_u, np.nan)
    # standard error from every valid pair term (S N of them), not only from S seed means
    n_all = ok.sum((0, 1))                                         # (M,)
    mu = terms.sum((0, 1)) / np.maximum(n_all, 1)
    var = (np.where(ok[:, :, None, :], (terms - mu) ** 2, 0.0)).sum((0, 1)) / np.maximum(n_all - 1, 1)
    se = np.where(n_all > 1, np.sqrt(var / np.maximum(n_all, 1)), np.nan) / scale[wrt][:, None]
    dof = np.broadcast_to(np.maximum(n_all - 1, 0), se.shape)
    nan = np.full((D, Y.shape[-1]), np.nan)
    return _make(g_u / scale[wrt][None, :, None], value, nan, extra, "es", sigma, N, len(X), se=se, dof=dof)


def fd_points(theta0: ArrayLike, scale: ArrayLike, idx: ArrayLike, step: float) -> np.ndarray:
    """(2 P, n) points theta0 +- step * scale_i e_i for the P parameters ``idx`` (the P
    plus points first): central finite differences (:func:`fd_derivative`)."""
    theta0, scale = np.asarray(theta0, np.float32), np.asarray(scale, np.float32)
    idx = np.asarray(idx, np.int64)
    H = np.zeros((len(idx), len(theta0)), np.float32)
    H[np.arange(len(idx)), idx] = step * scale[idx]
    return np.concatenate([theta0 + H, theta0 - H])


def fd_derivative(values: ArrayLike, scale: ArrayLike, idx: ArrayLike, step: float) -> np.ndarray:
    """Central differences (P, M) [measure unit / parameter unit] from the measures
    ``values`` (2 P, M) at :func:`fd_points`."""
    v = np.asarray(values, np.float64)
    P = len(idx)
    h = step * np.asarray(scale, np.float64)[np.asarray(idx, np.int64)]
    return (v[:P] - v[P:]) / (2.0 * h[:, None])


def choose_estimator(*, body_measures: bool = True, ground_contact: bool, limit_contact: bool = False,
                     peak_load_bw: float | None = None, limit_fraction: float | None = None) -> tuple[str, str]:
    """The estimator ``--estimator auto`` uses for a problem, and why. The one place of the
    rule; the gradient study (``docs/gradients.md``) is to refine it.

    * No body measure asked for (only ``rhythm_hz``): ``fwd``. The rhythm generators of
      every mjxgait network take no sensory input (``SpinalController.step``: the RG
      integrates its own state, the MLR and the contralateral RG only), so the jvp of the
      rhythm never passes through the body and is exact at any horizon (measured on
      single_joint: 0.2 % from Eq. 5.1's derivative, equal to central differences).
    * Ground contact or a joint on its limit in the nominal rollout: ``es``. MJX treats both
      as constraints, and forward tangents through them are useless for gait measures.
      Ground contact (single_joint as configured, feet touching, peaks 4-13 BW): max
      |d joint angle / d hip.mn.theta| grew 0.56, 1.2e3, 4.9e12, 3.3e18, 5.3e24 rad per
      unit in successive 0.5-s blocks and overflowed to NaN at 2.4 s. Joint limits only
      (feet lifted, ``harness.rest_length = 0.45``; a joint within 1 deg of its range in
      48 % of the samples, mostly the hanging knees on their -5 deg extension limit): the
      10-s tangents stay finite but describe roughness, not trend. d RMS(hip_r) /
      d(hip.mn.theta / range) was 2531 +- 562 deg by
      forward mode (sigma 0.5 % of range, 2 seeds) and 102 +- 17 by ES (sigma 2 %); a scan
      of the measure showed a 16-deg drop within 1 % of the range and wiggles of up to
      0.8 deg between points 0.03 % apart. Of 9 body-measure derivatives more than 2 SE
      from 0 under both estimators, 4 had the same sign (``docs/sensitivity.md``).
    * Neither: ``fwd`` (a smooth rollout; the jvp is the exact derivative).

    ``limit_contact``: some alive sample after skip_s has a joint within 1 deg of its range.
    Returns (estimator, reason)."""
    if not body_measures:
        return "fwd", ("only the rhythm generator's frequency is asked for: it takes no sensory "
                       "input, so forward mode is exact")
    what = [w for w, on in ((f"ground contact (peak foot load {peak_load_bw:.3g} BW)"
                             if peak_load_bw is not None else "ground contact", ground_contact),
                            (f"joints on their limits ({100 * limit_fraction:.0f} % of samples)"
                             if limit_fraction is not None else "joints on their limits", limit_contact))
            if on]
    if what:
        return "es", (f"{' and '.join(what)} in the nominal rollout: forward tangents through MJX "
                      "constraints are useless for gait measures, so the zeroth-order antithetic "
                      "ES estimate is used")
    return "fwd", "no ground contact and no joint on its limit in the nominal rollout: forward mode is exact"


def normalized(deriv: ArrayLike, ranges: ArrayLike) -> np.ndarray:
    """d measure / d(param / range) = deriv (D, M) x range (D,): the change of the measure
    when a parameter moves across its whole range, linearly extrapolated (comparable
    across parameters of any unit)."""
    return np.asarray(deriv) * np.asarray(ranges)[:, None]


def top_k(values: ArrayLike, se: ArrayLike, names: Sequence[str], k: int = 10) -> list[list[tuple[str, float, float]]]:
    """Per measure (columns of ``values`` (D, M)), the ``k`` parameters of largest |value|
    (NaN last) as (name, value, se)."""
    out = []
    for m in range(values.shape[1]):
        v = np.asarray(values[:, m], np.float64)
        order = np.argsort(np.where(np.isfinite(v), -np.abs(v), np.inf), kind="stable")[:k]
        out.append([(names[i], float(v[i]), float(se[i, m])) for i in order])
    return out


def group_of(name: str) -> str:
    """Group of a hierarchical parameter name: its first component (a CPG unit ``hip1``,
    the shared RG ``rg``, the exteroceptors ``snf``/``sng``, ``muscle``, ``ol``), and two
    components for the reflex controllers (``reflex.m1``, ``reflex.gh``, ...)."""
    parts = name.split(".")
    return ".".join(parts[:2]) if parts[0] == "reflex" and len(parts) > 2 else parts[0]


def group_kind(group: str, cpg_names: Sequence[str] = ()) -> str:
    """"CPG" (a CPG unit), "network" (shared RG, exteroceptor SNs, muscle weights),
    "reflex", "open loop" or "other"."""
    if group in cpg_names:
        return "CPG"
    if group in ("rg", "snf", "sng", "muscle"):
        return "network"
    if group.startswith("reflex"):
        return "reflex"
    return "open loop" if group == "ol" else "other"


def param_groups(names: Sequence[str]) -> list[tuple[str, int, int]]:
    """Runs of equal :func:`group_of` in ``names`` order: [(group, start, stop)]."""
    out = []
    for i, n in enumerate(names):
        g = group_of(n)
        if out and out[-1][0] == g:
            out[-1] = (g, out[-1][1], i + 1)
        else:
            out.append((g, i, i + 1))
    return out
