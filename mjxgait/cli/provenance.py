"""Provenance of the command-line runs' summaries: the code version (``git describe`` of the
checkout, else the installed version), the installed jax/mujoco versions and the units of the
``summary.json`` entries (:data:`SUMMARY_UNITS`, :data:`SWEEP_UNITS`)."""
from __future__ import annotations

import subprocess
from pathlib import Path

_PKG = Path(__file__).resolve().parents[1]   # the mjxgait package folder

# Units of the summary.json entries written by simulate (and the sweep's best/); fractions
# and similarities are dimensionless ("1").
SUMMARY_UNITS = {
    "distance_m": "m", "speed_m_s": "m/s", "fall_time_s": "s", "duration_s": "s",
    "period_s": "s (stride period)", "stride_length_m": "m", "cadence_steps_min": "steps/min",
    "double_support": "1 (fraction of the stride with both feet loaded)",
    "step_asymmetry": "1 (|1 - 2 f|, f = phase of the left heel strike in the right stride)",
    "xcorr_period_s": "s", "xcorr_phase_s": "s", "cpg_frequency_hz": "Hz",
    "xcorr": "1 (normalised cross-correlation with the human reference)",
    "work_pos_j": "J (positive muscle work)", "wall_s": "s (wall clock)",
    "fitness": "1 (weighted objective, higher is better)",
    "trajectory.npz": "t s; pelvis_x/z m; pelvis_vx/vz m/s; trunk_angle, joint_angles rad; "
                      "excitation, activation 1; muscle_force N; muscle_power W; "
                      "grf_heel/grf_toe body weights (BW); qpos MuJoCo generalised coordinates (m, rad)",
}
SWEEP_UNITS = {"best_score": "1 (fitness, higher is better)", "wall_s": "s (wall clock)",
               "optimizer_wall_s": "s (wall clock)", "sim_seconds": "s (simulated time, all rollouts)"}


def code_version() -> str:
    """``git describe --always --dirty --tags`` of the checkout the package runs from, else
    the installed package's version."""
    repo = _PKG.parent
    if (repo / ".git").exists():
        try:
            r = subprocess.run(["git", "-C", str(repo), "describe", "--always", "--dirty", "--tags"],
                               capture_output=True, text=True, timeout=5)
            if r.returncode == 0 and r.stdout.strip():
                return "git:" + r.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    try:
        from importlib.metadata import version
        return version("mjxgait")
    except Exception:          # not installed (plain PYTHONPATH checkout)
        from mjxgait.core.version import __version__
        return __version__


def provenance(seed: int) -> dict:
    """``seed`` (the config's), ``code_version``, ``versions`` (jax, jaxlib, mujoco,
    mujoco-mjx: :mod:`mjxgait.core.versions`) and ``units`` for a summary."""
    from mjxgait.core.versions import installed_versions
    return {"seed": seed, "code_version": code_version(), "versions": installed_versions(),
            "units": SUMMARY_UNITS}
