#!/usr/bin/env python
"""Regenerate ``mjxgait/data/reference_default.npz`` from the shared human data.

    python scripts/build_reference.py [--data DIR] [--out FILE] [--n-ref N]

Sources (see ``mjxgait/data/REFERENCE_LICENSE.md``):
- ``DIR/falisse2019_subject1_walking/`` (MIT, primary): right-leg joint angles, EMG and
  vertical GRF of 11 strides (``per_trial.npz``, 100 samples per cycle on
  ``linspace(0, 100, 100)`` %, both ends right heel strike); mean and spread over strides.
- ``DIR/myoassist_reflex_reference/`` (Apache-2.0, secondary, human-data provenance NOT
  documented upstream): only source for glut_max, iliopsoas and bifemsh EMG (single
  curve, no spread -> std = NaN).

Processing (thesis §4.2): each stride is closed with a linear window over the last 10 % of
the cycle and resampled to ``n_ref`` uniform phases in [0, 1); mean and sample std
(ddof=1) over strides; EMG channels are divided by the peak of their mean curve, grouped
channels averaged, and the group renormalised to peak 1; the left leg is the right leg
shifted by half a cycle (one leg measured, so the averaging of step 4 is not possible).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mjxgait.analysis import reference as R
from mjxgait.analysis import reference_sources as S
from mjxgait.core.types import JOINT_NAMES, JOINTS_PER_LEG, MUSCLE_NAMES, MUSCLES_PER_LEG, SIDES

FALISSE = "falisse2019_subject1_walking"
MYO = "myoassist_reflex_reference"
BLEND = 0.1


def _trials_to_uniform(a: np.ndarray, n_ref: int) -> np.ndarray:
    """(n_phase, ..., n_trials) closed cycles -> (..., n_trials, n_ref) periodic."""
    a = np.moveaxis(np.asarray(a, np.float64), 0, -1)
    return R.closed_to_uniform(a, n_ref, BLEND)


def build_reference(data_dir, n_ref: int = 100) -> R.Reference:
    data_dir = Path(data_dir)
    fpath = data_dir / FALISSE / "per_trial.npz"
    if not fpath.is_file():
        raise ValueError(f"missing {fpath} (use --data DIR with the shared data folder)")
    with np.load(fpath, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    n_tr = d["q_all"].shape[-1]
    q_names, emg_names = list(d["q_names"]), list(d["emg_names"])
    # cross-check per-trial means against the published mean table (loader exercised too)
    kin = S.load_phase_csv(data_dir / FALISSE / "kinematics_mean_std.csv", n_rows=d["q_all"].shape[0])
    m_csv, _ = S.mean_std_columns(kin, ["hip_flexion", "knee_angle", "ankle_angle"])

    names, mean, std, prov = [], [], [], []

    def add(name, m, s, p):
        names.append(name), mean.append(m), std.append(s), prov.append(p)

    # ---- joints [deg -> rad], right leg measured, left = half-cycle shift
    src = f"{FALISSE}/per_trial.npz q_all"
    for j in JOINTS_PER_LEG:
        col = S.OPENSIM_JOINTS[j]
        raw = d["q_all"][:, q_names.index(col), :]
        if np.max(np.abs(raw.mean(-1) - m_csv[["hip", "knee", "ankle"].index(j)])) > 1e-3:
            raise ValueError(f"per_trial.npz {col} disagrees with kinematics_mean_std.csv")
        cyc = np.deg2rad(_trials_to_uniform(raw, n_ref))  # (n_trials, n_ref)
        m, s = cyc.mean(0), cyc.std(0, ddof=1)
        for side, (mm, ss) in zip(SIDES, ((m, s), (R.half_shift(m), R.half_shift(s)))):
            shift = "" if side == "r" else ", left = right shifted by half a cycle"
            add(f"{j}_{side}", mm, ss, f"{src} '{col}' (deg->rad, {n_tr} strides, mean/std{shift})")

    # ---- EMG (peak-normalised envelopes)
    myo = S.load_phase_csv(data_dir / MYO / "ref_emg_100.csv", n_rows=100)
    phase = np.arange(n_ref) / n_ref
    for mu in MUSCLES_PER_LEG:
        ds, chans = S.EMG_SOURCES[mu]
        if ds == "falisse2019":
            ms, vs = [], []
            for c in chans:
                cyc = _trials_to_uniform(d["emg_all"][:, emg_names.index(c), :], n_ref)
                cyc = cyc[np.all(np.isfinite(cyc), axis=-1)]  # valid trials only
                pk = cyc.mean(0).max()
                ms.append(cyc.mean(0) / pk), vs.append((cyc / pk).var(0, ddof=1))
            m, s = np.mean(ms, 0), np.sqrt(np.mean(vs, 0))
            pk = m.max()
            m, s = m / pk, s / pk
            p = (f"{FALISSE}/per_trial.npz emg_all {'+'.join(chans)} (valid strides, channel "
                 "peak-normalised, averaged, peak 1)")
        else:
            m = R.periodic_interp(myo[chans[0]], phase, myo["phase"])
            m, s = m / m.max(), np.full(n_ref, np.nan)
            p = (f"{MYO}/ref_emg_100.csv {chans[0]} (SECONDARY: human-data provenance undocumented "
                 "upstream; single curve, no std; peak 1)")
        for side, (mm, ss) in zip(SIDES, ((m, s), (R.half_shift(m), R.half_shift(s)))):
            add(f"emg.{mu}_{side}", mm, ss, p + ("" if side == "r" else ", left = half-cycle shift"))

    # ---- vertical GRF [body weight]
    gi = list(d["grf_names"]).index("grf_vertical")
    cyc = _trials_to_uniform(d["grf_all"][:, gi, :], n_ref) / 100.0
    m, s = cyc.mean(0), cyc.std(0, ddof=1)
    for side, (mm, ss) in zip(SIDES, ((m, s), (R.half_shift(m), R.half_shift(s)))):
        add(f"grf.vertical_{side}", mm, ss, f"{src.replace('q_all', 'grf_all')} grf_vertical (%BW/100)"
            + ("" if side == "r" else ", left = half-cycle shift"))
    late = np.nonzero((phase > 0.3) & (m < 0.02))[0]
    toe_off = float(phase[late[0]]) if late.size else float("nan")

    order = [*JOINT_NAMES, *(f"emg.{m}" for m in MUSCLE_NAMES), "grf.vertical_r", "grf.vertical_l"]
    idx = [names.index(n) for n in order]
    return R.Reference(
        phase=phase, mean=np.stack(mean)[idx], std=np.stack(std)[idx], signal_names=tuple(order),
        provenance=tuple(prov[i] for i in idx), stride_time_s=float(np.mean(d["stride_time_s"])),
        speed_m_s=float(np.mean(d["speed_m_s"])), stride_length_m=float(np.mean(d["stride_length_m"])),
        toe_off_frac=toe_off)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default="/work/shared/data", help="shared data folder")
    ap.add_argument("--out", default=str(R.DEFAULT_REFERENCE_FILE))
    ap.add_argument("--n-ref", type=int, default=100)
    a = ap.parse_args(argv)
    try:
        ref = build_reference(a.data, a.n_ref)
    except ValueError as e:
        print(f"build_reference: error: {e}", file=sys.stderr)
        return 2
    R.save_reference(ref, a.out)
    print(f"wrote {a.out}: {len(ref.signal_names)} signals x {ref.n_ref} phases; stride "
          f"{ref.stride_time_s:.4f} s, {ref.speed_m_s:.4f} m/s, {ref.stride_length_m:.4f} m, "
          f"toe off {ref.toe_off_frac:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
