"""Check the compliant muscle and the Bhargava 2004 energy model against OpenSim 4.6.

    python scripts/opensim_muscle_check.py                 # the table (about 30 s)
    python scripts/opensim_muscle_check.py --record-gait   # first re-record the gait input

The gait input (``tests/data/gait_mtu.npz``) is the MTU length and activation of every
muscle over 2 s (t = 1..3 s, 10-ms samples) of the shipped ``human_walk`` gait, simulated
here with the rigid muscles: the numbers are ours, derived from the gait2d model.
Writes ``docs/results/muscle_opensim.{json,md}``; ``tests/test_muscle_opensim.py`` asserts
the same limits (tendon force RMS <= 3 % F_max, fibre length RMS <= 5 % l_opt, energy
within 10 %).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GAIT = ROOT / "tests" / "data" / "gait_mtu.npz"
MUSCLES = ("soleus_r", "gastroc_r", "tib_ant_r", "vasti_r", "rect_fem_r", "hamstrings_r",
           "bifemsh_r", "glut_max_r", "iliopsoas_r")


def record_gait(path: Path = GAIT) -> None:
    import jax
    import mujoco
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    ex = build_experiment(load_config("human_walk").with_(duration_s=3.0))
    res = jax.jit(ex.rollout)(ex.initial_theta()[None])
    t = np.asarray(res.traj.t[0])
    keep = t >= 1.0 - 1e-6
    m, gm = ex.gm.mj_model, ex.gm
    d = mujoco.MjData(m)
    lmt = []
    for q in np.asarray(res.qpos[0])[keep]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_tendon(m, d)
        lmt.append(d.ten_length[m.actuator_trnid[gm.muscle_actuator_ids, 0]].copy())
    np.savez_compressed(path, t=t[keep], lmt=np.asarray(lmt, np.float32),
                        act=np.asarray(res.traj.activation[0])[keep].astype(np.float32))
    print(f"wrote {path}")


def gait_input(muscle: str) -> dict:
    from mjxgait.core.types import MUSCLE_NAMES
    g = np.load(GAIT)
    i = MUSCLE_NAMES.index(muscle)
    return {"t": g["t"].astype(float), "lmt": g["lmt"][:, i].astype(float), "act": g["act"][:, i].astype(float)}


def run(muscles=MUSCLES) -> list[dict]:
    from mjxgait.benchmarks import opensim_muscle as om
    rows = []
    for mus in muscles:
        p = om.h0918_params(mus)
        for case in om.cases(mus, p, gait_input(mus)):
            rows.append(om.compare(p, case))
    return rows


def table(rows) -> str:
    out = ["| muscle | input | tendon force RMS [% F_max] | fibre length RMS [% l_opt] | energy ours / OpenSim [J] | energy error |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['muscle']} | {r['case']} | {100 * r['force_rms_fmax']:.2f} | {100 * r['fiber_rms_lopt']:.2f} "
                   f"| {r['energy_ours_j']:.2f} / {r['energy_opensim_j']:.2f} | {100 * r['energy_rel']:.1f} % |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record-gait", action="store_true", help="re-record tests/data/gait_mtu.npz first")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results", help="folder for the json/md table")
    a = ap.parse_args(argv)
    if a.record_gait or not GAIT.is_file():
        record_gait()
    rows = run()
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "muscle_opensim.json").write_text(json.dumps(rows, indent=1))
    md = table(rows)
    (a.out / "muscle_opensim.md").write_text(md + "\n")
    print(md)
    worst = {k: max(r[k] for r in rows) for k in ("force_rms_fmax", "fiber_rms_lopt", "energy_rel")}
    print(f"worst: force {100 * worst['force_rms_fmax']:.2f} % F_max, fibre {100 * worst['fiber_rms_lopt']:.2f} % l_opt, "
          f"energy {100 * worst['energy_rel']:.1f} %")
    return 0 if worst["force_rms_fmax"] <= 0.03 and worst["fiber_rms_lopt"] <= 0.05 and worst["energy_rel"] <= 0.10 else 1


if __name__ == "__main__":
    sys.exit(main())
