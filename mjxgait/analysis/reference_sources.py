"""Reference sources: the text file formats of gait data and the mapping of the source
datasets onto gait2d (used by ``scripts/build_reference.py`` and for a user's own walk).

File formats: phase-table CSV (first column ``phase_pct`` in %, then numeric columns,
e.g. ``<name>_mean``/``<name>_std``) and OpenSim ``.mot``/``.sto`` (header until
``endheader``, then a whitespace table with a ``time`` column). Malformed files raise
``ValueError`` naming the file and the problem. :func:`reference_from_mot` builds a
joint-angle :class:`~mjxgait.analysis.reference.Reference` from a ``.mot`` walk segment
with the §4.2 preprocessing of :mod:`mjxgait.analysis.reference`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxgait.analysis.reference import (Reference, blend_periodic, estimate_period, periodic_interp,
                                        resample_uniform, symmetrise)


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
