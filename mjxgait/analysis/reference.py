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

File formats: phase-table CSV (first column ``phase_pct`` in %, then numeric columns,
e.g. ``<name>_mean``/``<name>_std``) and OpenSim ``.mot``/``.sto`` (header until
``endheader``, then a whitespace table with a ``time`` column). Malformed files raise
``ValueError`` naming the file and the problem.

``load_default_reference()`` reads ``mjxgait/data/reference_default.npz`` (built by
``scripts/build_reference.py`` from /work/shared/data; attribution in
``mjxgait/data/REFERENCE_LICENSE.md``) and needs nothing outside the package.
"""
from __future__ import annotations

import dataclasses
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
    meta_fields=["signal_names", "provenance", *_SCALARS])


# ----------------------------------------------------------------------------- loaders
def _read_lines(path) -> list[str]:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"reference file not found: {path}")
    return path.read_text().splitlines()


def _parse_rows(rows, names, path, first_line):
    data = []
    for i, line in enumerate(rows):
        parts = line.replace(",", " ").split()
        if not parts:
            continue
        if len(parts) != len(names):
            raise ValueError(f"{path}: line {first_line + i}: {len(parts)} fields, header has {len(names)}")
        try:
            data.append([float(p) for p in parts])
        except ValueError:
            raise ValueError(f"{path}: line {first_line + i}: non-numeric value in {line[:80]!r}") from None
    if not data:
        raise ValueError(f"{path}: no data rows")
    arr = np.asarray(data, dtype=np.float64)
    return {n: arr[:, j] for j, n in enumerate(names)}


def load_phase_csv(path, n_rows: int | None = None, required=()) -> dict[str, np.ndarray]:
    """Phase-table CSV -> {column: (n,) float64}; ``"phase"`` holds the cycle fraction.

    First column must be ``phase_pct`` (0..100) or ``phase`` (0..1); values increasing.
    ``n_rows`` (if given) is the expected number of data rows; ``required`` lists column
    names that must be present. Raises ValueError on any deviation.
    """
    lines = _read_lines(path)
    if not lines:
        raise ValueError(f"{path}: empty file")
    names = [c.strip() for c in lines[0].split(",")]
    if names[0] not in ("phase_pct", "phase"):
        raise ValueError(f"{path}: first column must be 'phase_pct' or 'phase', got {names[0]!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: duplicate column names")
    missing = [c for c in required if c not in names]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    cols = _parse_rows(lines[1:], names, path, 2)
    ph = cols.pop(names[0]) / (100.0 if names[0] == "phase_pct" else 1.0)
    if n_rows is not None and ph.shape[0] != n_rows:
        raise ValueError(f"{path}: expected {n_rows} rows, got {ph.shape[0]}")
    if ph.shape[0] < 4 or np.any(np.diff(ph) <= 0) or ph[0] < 0 or ph[-1] > 1 + 1e-9:
        raise ValueError(f"{path}: phase column must increase within [0, 100] %")
    for k, v in cols.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{path}: column {k!r} has non-finite values")
    cols["phase"] = ph
    return cols


def mean_std_columns(table: dict, names) -> tuple[np.ndarray, np.ndarray]:
    """Stack ``<name>_mean`` / ``<name>_std`` columns -> (mean, std) of shape (len(names), n)."""
    miss = [f"{n}_{s}" for n in names for s in ("mean", "std") if f"{n}_{s}" not in table]
    if miss:
        raise ValueError(f"missing mean/std columns {miss}")
    return (np.stack([table[f"{n}_mean"] for n in names]),
            np.stack([table[f"{n}_std"] for n in names]))


def load_mot(path) -> dict[str, np.ndarray]:
    """OpenSim ``.mot``/``.sto`` -> {column: (n,)}. Header lines until ``endheader``, then
    column names (must include ``time``), then a whitespace (or tab) table. If the header
    says ``inDegrees=yes`` the values are kept in degrees and ``"_in_degrees"`` is set to 1.
    """
    lines = _read_lines(path)
    try:
        end = next(i for i, l in enumerate(lines) if l.strip().lower() == "endheader")
    except StopIteration:
        raise ValueError(f"{path}: no 'endheader' line (not an OpenSim .mot/.sto file)") from None
    header = " ".join(lines[:end]).lower().replace(" ", "")
    k = end + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k >= len(lines):
        raise ValueError(f"{path}: no column names after endheader")
    names = lines[k].split()
    if "time" not in names:
        raise ValueError(f"{path}: no 'time' column (columns: {names[:8]}...)")
    cols = _parse_rows(lines[k + 1:], names, path, k + 2)
    if np.any(np.diff(cols["time"]) <= 0):
        raise ValueError(f"{path}: time column must increase")
    cols["_in_degrees"] = np.asarray(1.0 if "indegrees=yes" in header else 0.0)
    return cols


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


# ------------------------------------------------------------- mapping onto gait2d
#: gait2d joint -> OpenSim coordinate (gait2392/Rajagopal; same sign conventions, degrees upstream).
OPENSIM_JOINTS = {"hip": "hip_flexion", "knee": "knee_angle", "ankle": "ankle_angle"}
#: gait2d muscle -> (dataset, channels averaged after per-channel peak normalisation).
#: falisse2019 has no glut_max / iliopsoas / bifemsh EMG: those come from myoassist
#: (secondary source, provenance undocumented upstream).
EMG_SOURCES = {
    "hamstrings": ("falisse2019", ("hamstrings_lateralis", "hamstrings_medialis")),
    "bifemsh": ("myoassist", ("BFSH",)),
    "glut_max": ("myoassist", ("GLU",)),
    "iliopsoas": ("myoassist", ("HFL",)),
    "rect_fem": ("falisse2019", ("rectus_femoris",)),
    "vasti": ("falisse2019", ("vastus_lateralis", "vastus_medialis")),
    "gastroc": ("falisse2019", ("gastrocnemius_lateralis", "gastrocnemius_medialis")),
    "soleus": ("falisse2019", ("soleus",)),
    "tib_ant": ("falisse2019", ("tibialis_anterior",)),
}


def myoassist_to_opensim_deg(table: dict) -> dict[str, np.ndarray]:
    """Geyer/Song joint angles of myoassist (deg, ipsi = right) -> OpenSim signs (deg):
    hip = 180 - ipsi_hip, knee = ipsi_knee - 180, ankle = 90 - ipsi_ankle (conversion from
    the dataset's meta.json, checked there against falisse2019 with r >= 0.95)."""
    out = {}
    for side, pre in (("r", "ipsi"), ("l", "contra")):
        out[f"hip_{side}"] = 180.0 - table[f"{pre}_hip"]
        out[f"knee_{side}"] = table[f"{pre}_knee"] - 180.0
        out[f"ankle_{side}"] = 90.0 - table[f"{pre}_ankle"]
    return out


def reference_from_mot(path, *, t_ic: float | None = None, period: float | None = None,
                       n_ref: int = 100, dt: float | None = None, speed_m_s: float = float("nan"),
                       stride_length_m: float = float("nan")) -> Reference:
    """Joint-angle Reference from a user's OpenSim ``.mot``/``.sto`` walk segment (§4.2).

    Columns ``hip_flexion_r``, ``knee_angle_r``, ``ankle_angle_r`` are required (``_l``
    optional; if present the legs are averaged by half-cycle shift). ``t_ic``: time of a
    right initial contact (cycle start; default first sample). ``period``: stride time [s]
    (default: :func:`estimate_period` of the right knee). ``dt``: resampling step (default
    the rounded median step). Extra samples beyond one period (up to one more period) are
    blended into the cycle start (:func:`blend_periodic`). std is NaN (one cycle)."""
    d = load_mot(path)
    need = [f"{OPENSIM_JOINTS[j]}_r" for j in ("hip", "knee", "ankle")]
    miss = [c for c in need if c not in d]
    if miss:
        raise ValueError(f"{path}: missing columns {miss}")
    has_left = all(f"{OPENSIM_JOINTS[j]}_l" in d for j in ("hip", "knee", "ankle"))
    legs = ("r", "l") if has_left else ("r",)
    x = np.stack([d[f"{OPENSIM_JOINTS[j]}_{s}"] for s in legs for j in ("hip", "knee", "ankle")])
    if float(d["_in_degrees"]):
        x = np.deg2rad(x)
    t = d["time"]
    dt = float(np.round(np.median(np.diff(t)), 6)) if dt is None else float(dt)
    tu, xu = resample_uniform(t, x, dt)
    k0 = int(np.searchsorted(tu, tu[0] if t_ic is None else t_ic - 1e-9))
    xu = xu[:, k0:]
    period = estimate_period(xu[1], dt) if period is None else float(period)
    n_per = int(round(period / dt))
    n = xu.shape[-1]
    if n < n_per + 1:
        raise ValueError(f"{path}: {n * dt:.3f} s after t_ic is shorter than one period ({period:.3f} s)")
    cyc = blend_periodic(xu[:, : min(n, 2 * n_per)], n_per)
    cyc = periodic_interp(cyc, np.arange(n_ref) / n_ref)
    right, left = symmetrise(cyc[:3], cyc[3:] if has_left else None)
    names = tuple(f"{j}_{s}" for s in ("r", "l") for j in ("hip", "knee", "ankle"))
    how = "both legs averaged by half-cycle shift" if has_left else "left = right shifted by half a cycle"
    prov = tuple(f"{Path(path).name}: {OPENSIM_JOINTS[n[:-2]]} (resampled dt={dt}, period={period:.4f} s, "
                 f"blended; {how})" for n in names)
    mean = np.concatenate([right, left])
    return Reference(phase=np.arange(n_ref) / n_ref, mean=mean, std=np.full_like(mean, np.nan),
                     signal_names=names, provenance=prov, stride_time_s=period,
                     speed_m_s=speed_m_s, stride_length_m=stride_length_m)


# ------------------------------------------------------------------------ package file
def save_reference(ref: Reference, path) -> None:
    """Write ``ref`` as a compact npz (float32 curves, no pickles)."""
    np.savez_compressed(
        path, phase=np.asarray(ref.phase, np.float32), mean=np.asarray(ref.mean, np.float32),
        std=np.asarray(ref.std, np.float32), signal_names=np.asarray(ref.signal_names),
        provenance=np.asarray(ref.provenance),
        **{k: np.asarray(getattr(ref, k), np.float64) for k in _SCALARS})


def load_reference(path) -> Reference:
    """Read a file written by :func:`save_reference` (validated)."""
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
                     **{k: float(d[k]) for k in _SCALARS})


def load_default_reference(signals=None) -> Reference:
    """The reference shipped in the package (``MJXGAIT_REFERENCE`` env var overrides the
    path). ``signals``: optional list of names to select, in order."""
    ref = load_reference(os.environ.get("MJXGAIT_REFERENCE", DEFAULT_REFERENCE_FILE))
    return ref if signals is None else ref.select(signals)
