"""Human reference gait cycle: loaders, §4.2 preprocessing, mapping onto gait2d.

A :class:`Reference` holds ONE gait cycle of every reference signal on a uniform phase
grid ``phase = arange(n_ref) / n_ref`` in [0, 1) (0 = right initial contact, periodic:
sample ``n_ref`` would equal sample 0). Signal names follow the package conventions
(``mjxgait.core.types``):

- joints: ``"hip_r", "knee_r", "ankle_r", "hip_l", ...`` [rad], OpenSim signs
  (hip flexion > 0, knee flexion < 0, ankle dorsiflexion > 0);
- EMG envelopes: ``"emg.<muscle>_<side>"`` (``MUSCLE_NAMES``), mean curve peak = 1;
- vertical ground reaction: ``"grf.vertical_r"`` [body weight].

Preprocessing (thesis §4.2, four steps): (1) :func:`resample_uniform` onto an even grid,
(2) :func:`estimate_period` (the thesis picked T by eye from the knee angle; we take the
autocorrelation peak), (3) :func:`blend_periodic` / :func:`close_cycle` (linear window so
that the cycle's end meets its start), (4) :func:`symmetrise` (left = right shifted by
half a cycle, averaged when both legs exist).

The text file formats (phase-table CSV, OpenSim ``.mot``) and the mapping of the source
datasets onto gait2d are in :mod:`mjxgait.analysis.reference_sources`.

``load_default_reference()`` reads ``mjxgait/data/reference_default.npz`` (built by
``scripts/build_reference.py`` from /work/shared/data; attribution in
``mjxgait/data/REFERENCE_LICENSE.md``) and needs nothing outside the package; the
``MJXGAIT_REFERENCE`` environment variable names another file. It is the one place that
reads that variable; the Experiment loads the reference once and the run records its
``path`` and ``sha256`` (``summary.json``, key ``reference``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
DEFAULT_REFERENCE_FILE = DATA_DIR / "reference_default.npz"
_SCALARS = ("stride_time_s", "speed_m_s", "stride_length_m", "toe_off_frac")


@dataclasses.dataclass(frozen=True)
class Reference:
    """One reference gait cycle (a JAX pytree: ``phase``, ``mean``, ``std`` are leaves).

    Attributes:
      phase:        (n_ref,) cycle fraction in [0, 1), uniform, 0 = right initial contact
      mean:         (n_signals, n_ref) mean curve per signal (units per signal, see module doc)
      std:          (n_signals, n_ref) spread over strides; NaN where the source has a single
                    curve (no spread available)
      signal_names: (n_signals,) names, e.g. "hip_r", "emg.soleus_l"
      provenance:   (n_signals,) source of each signal (dataset, columns, processing)
      stride_time_s, speed_m_s, stride_length_m, toe_off_frac: scalars (float)
      path, sha256: the file it was loaded from and its SHA-256 ("" if built in memory)
    """

    phase: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    signal_names: tuple[str, ...]
    provenance: tuple[str, ...]
    stride_time_s: float
    speed_m_s: float
    stride_length_m: float
    toe_off_frac: float = float("nan")
    path: str = ""
    sha256: str = ""

    def __post_init__(self):
        if not all(hasattr(x, "shape") for x in (self.phase, self.mean, self.std)):
            return  # placeholder leaves during JAX pytree transforms: nothing to check
        n = len(self.signal_names)
        if len(self.provenance) != n:
            raise ValueError(f"Reference: {n} signal names but {len(self.provenance)} provenance strings")
        if np.shape(self.mean) != np.shape(self.std) or np.shape(self.mean)[:1] != (n,):
            raise ValueError(f"Reference: mean {np.shape(self.mean)} / std {np.shape(self.std)} "
                             f"do not match {n} signals")
        if np.shape(self.mean)[1:] != np.shape(self.phase):
            raise ValueError("Reference: mean and phase lengths differ")

    @property
    def n_ref(self) -> int:
        return int(np.shape(self.phase)[0])

    def index(self, name: str) -> int:
        try:
            return self.signal_names.index(name)
        except ValueError:
            raise ValueError(f"unknown reference signal {name!r}; have {list(self.signal_names)}") from None

    def select(self, names) -> "Reference":
        """Sub-reference with the given signals, in that order."""
        idx = [self.index(n) for n in names]
        return dataclasses.replace(
            self, mean=np.asarray(self.mean)[idx], std=np.asarray(self.std)[idx],
            signal_names=tuple(names), provenance=tuple(self.provenance[i] for i in idx))

    def resample(self, n_ref: int) -> "Reference":
        """Same cycle on a uniform grid of ``n_ref`` points (periodic linear interpolation)."""
        phase = np.arange(n_ref) / n_ref
        return dataclasses.replace(self, phase=phase, mean=periodic_interp(self.mean, phase),
                                   std=periodic_interp(self.std, phase))


jax.tree_util.register_dataclass(
    Reference, data_fields=["phase", "mean", "std"],
    meta_fields=["signal_names", "provenance", *_SCALARS, "path", "sha256"])


# ------------------------------------------------------------------- §4.2 preprocessing
def periodic_interp(x: ArrayLike, phase_new: ArrayLike,
                    phase_old: ArrayLike | None = None) -> np.ndarray | jax.Array:
    """Periodic linear interpolation along the last axis, the one implementation used by the
    reference preprocessing (NumPy, float64), the cross-correlation pattern bank and
    ``pattern_rmse`` (JAX, jit/vmap-traceable, float32) and the plots' reference overlay.

    ``x`` (..., n): one cycle sampled at ``phase_old`` (n,) increasing in [0, 1) (default the
    uniform grid ``arange(n)/n``); ``phase_new`` (*P) any real, taken mod 1 -> (..., *P).
    With NumPy inputs the result is NumPy float64; a JAX array (or tracer) in ``x`` or
    ``phase_new`` gives a JAX array in ``x``'s dtype. Between samples k and k+1 (the last
    wraps to the first) the value is (1 - f) x[k] + f x[k+1], f the fraction of the way.
    """
    use_jax = isinstance(x, jax.Array) or isinstance(phase_new, jax.Array)
    xp = jnp if use_jax else np
    if not use_jax:
        x, phase_new = np.asarray(x, np.float64), np.asarray(phase_new, np.float64)
    n = x.shape[-1]
    u = xp.mod(phase_new, 1.0)
    if phase_old is None:
        pos = u * n                                          # fractional sample index
    else:
        po = np.asarray(phase_old, np.float64)
        pos = xp.interp(u, np.concatenate([po, [po[0] + 1.0]]), np.arange(n + 1.0))
    i0 = xp.floor(pos)
    f = pos - i0
    i0 = i0.astype(np.int32) % n
    return x[..., i0] * (1 - f) + x[..., (i0 + 1) % n] * f


def resample_uniform(t: np.ndarray, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: (n,) uneven times and (..., n) values -> even grid ``t0 + k dt`` (linear)."""
    t = np.asarray(t, np.float64)
    tn = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    x = np.asarray(x, np.float64)
    flat = x.reshape(-1, x.shape[-1])
    return tn, np.stack([np.interp(tn, t, r) for r in flat]).reshape(x.shape[:-1] + (tn.size,))


def estimate_period(x: np.ndarray, dt: float, min_period: float = 0.5, max_period: float = 2.5) -> float:
    """Step 2: gait period [s] of an evenly sampled signal (n,) = lag of the highest
    normalised autocorrelation within [min_period, max_period] (parabolic refinement);
    lags leaving less than a fifth of the signal as overlap are not considered."""
    x = np.asarray(x, np.float64) - np.mean(x)
    n = x.size
    lo, hi = max(1, int(np.ceil(min_period / dt))), min(n - max(n // 5, 3), int(np.floor(max_period / dt)))
    if hi <= lo:
        raise ValueError("estimate_period: signal too short for the period range")
    ac = np.array([np.dot(x[:n - k], x[k:]) / (np.linalg.norm(x[:n - k]) * np.linalg.norm(x[k:]) + 1e-12)
                   for k in range(lo - 1, hi + 2)])
    i = int(np.argmax(ac[1:-1])) + 1
    den = ac[i - 1] - 2 * ac[i] + ac[i + 1]
    off = 0.5 * (ac[i - 1] - ac[i + 1]) / den if den < 0 else 0.0
    return float((lo - 1 + i + off) * dt)


def blend_periodic(x: np.ndarray, n_period: int) -> np.ndarray:
    """Step 3 for a segment longer than one cycle: ``x`` (..., n) with n > n_period.
    The m = n - n_period extra samples continue the cycle, so they are cross-faded over
    the cycle's first m samples with a linear window (weight of the continuation 1 -> 0):
    ``y[i] = (1 - i/m) x[n_period + i] + (i/m) x[i]``. Returns (..., n_period), periodic."""
    x = np.asarray(x, np.float64)
    m = x.shape[-1] - n_period
    if m <= 0 or m > n_period:
        raise ValueError(f"blend_periodic: need n_period < n <= 2 n_period, got n={x.shape[-1]}, n_period={n_period}")
    y = x[..., :n_period].copy()
    w = np.arange(m) / m
    y[..., :m] = (1 - w) * x[..., n_period:] + w * x[..., :m]
    return y


def close_cycle(x: np.ndarray, blend_frac: float = 0.1) -> np.ndarray:
    """Step 3 for a cycle given with both ends (x[..., 0] and x[..., -1] at the same event,
    e.g. ``phase_pct = linspace(0, 100, n)``): the end mismatch d = x[-1] - x[0] is removed
    by a linear window over the last ``blend_frac`` of the cycle (0 before, d at the end).
    Returns (..., n) with y[-1] == y[0]."""
    x = np.asarray(x, np.float64)
    n = x.shape[-1]
    m = max(2, int(round(blend_frac * (n - 1))))
    w = np.clip((np.arange(n) - (n - 1 - m)) / m, 0.0, 1.0)
    return x - (x[..., -1:] - x[..., :1]) * w


def closed_to_uniform(x: np.ndarray, n_ref: int, blend_frac: float = 0.1) -> np.ndarray:
    """Closed cycle (..., n) on ``linspace(0, 1, n)`` -> periodic (..., n_ref) on ``arange(n_ref)/n_ref``."""
    y = close_cycle(x, blend_frac)
    n = y.shape[-1]
    return periodic_interp(y[..., :-1], np.arange(n_ref) / n_ref, np.linspace(0, 1, n)[:-1])


def half_shift(x: np.ndarray) -> np.ndarray:
    """Shift a periodic cycle (..., n) by half a period: y(phase) = x(phase + 0.5)."""
    x = np.asarray(x)
    n = x.shape[-1]
    if n % 2:
        return periodic_interp(x, np.arange(n) / n + 0.5)
    return np.roll(x, -n // 2, axis=-1)


def symmetrise(right: np.ndarray, left: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Step 4: (right, left) cycles (..., n) with phase 0 = right IC. The left leg does what
    the right did half a cycle earlier: left(phi) = right(phi - 0.5). With both legs the
    symmetric right curve is the average of right and the half-shifted left."""
    r = np.asarray(right, np.float64)
    if left is not None:
        r = 0.5 * (r + half_shift(np.asarray(left, np.float64)))
    return r, half_shift(r)


# ------------------------------------------------------------------------ package file
def save_reference(ref: Reference, path) -> None:
    """Write ``ref`` as a compact npz (float32 curves, no pickles)."""
    np.savez_compressed(
        path, phase=np.asarray(ref.phase, np.float32), mean=np.asarray(ref.mean, np.float32),
        std=np.asarray(ref.std, np.float32), signal_names=np.asarray(ref.signal_names),
        provenance=np.asarray(ref.provenance),
        **{k: np.asarray(getattr(ref, k), np.float64) for k in _SCALARS})


def load_reference(path) -> Reference:
    """Read a file written by :func:`save_reference` (validated); ``path`` and ``sha256``
    record the file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"reference file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - any decoding problem is a bad file
        raise ValueError(f"{path}: not a reference npz ({e})") from None
    miss = [k for k in ("phase", "mean", "std", "signal_names", "provenance", *_SCALARS) if k not in d]
    if miss:
        raise ValueError(f"{path}: missing fields {miss}")
    if not np.all(np.isfinite(d["mean"])):
        raise ValueError(f"{path}: non-finite mean curves")
    return Reference(phase=d["phase"], mean=d["mean"], std=d["std"],
                     signal_names=tuple(str(s) for s in d["signal_names"]),
                     provenance=tuple(str(s) for s in d["provenance"]),
                     **{k: float(d[k]) for k in _SCALARS}, path=str(path.resolve()),
                     sha256=hashlib.sha256(path.read_bytes()).hexdigest())


def load_default_reference(signals=None) -> Reference:
    """The reference shipped in the package (``MJXGAIT_REFERENCE`` env var overrides the
    path). ``signals``: optional list of names to select, in order."""
    ref = load_reference(os.environ.get("MJXGAIT_REFERENCE", DEFAULT_REFERENCE_FILE))
    return ref if signals is None else ref.select(signals)
