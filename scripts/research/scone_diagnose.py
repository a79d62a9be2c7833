"""Issue 23 item 5: compare scone_gait10's components with OpenSim 4.6 one at a time.

Needs ``opensim`` 4.6 and SCONE's Human0914.osim in ``$MJXGAIT_SCONE_CASE`` (docs/scone.md;
SCONE's files are not in the repository). Prints JSON.

  python scripts/research/scone_diagnose.py contact           # foot forces at two poses, both simulators
  python scripts/research/scone_diagnose.py muscle RUN_DIR    # each muscle on the MTU trajectory of a run
  python scripts/research/scone_diagnose.py reflex RUN_DIR    # each reflex on the run's recorded states

contact: at the h0914 "stand" keyframe and at SCONE's initial state (sweeps/init_states/
scone_gait10.json after FixTkState), OpenSim's HuntCrossleyForce foot_r / foot_l (the
file's, velocities as in the state) against MuJoCo's contact forces of mj_forward at the
same qpos / qvel, and each sphere's depth in both (the bodies differ by the knee pivot fit).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

OS_COORD = {"pelvis_tx": "pelvis_tx", "pelvis_tz": "pelvis_ty", "pelvis_tilt": "pelvis_tilt",
            **{f"{j}_{s}": f"{o}_{s}" for s in "rl" for j, o in
               (("hip", "hip_flexion"), ("knee", "knee_angle"), ("ankle", "ankle_angle"))}}
SPHERES = {"heel_r": ("calcn_r", (0.01, 0.02, -0.005)), "toe_r": ("toes_r", (0.04, 0.02, 0.014)),
           "heel_l": ("calcn_l", (0.01, 0.02, 0.005)), "toe_l": ("toes_l", (0.04, 0.02, -0.014))}
R = 0.04


def case_file(name: str) -> Path:
    d = os.environ.get("MJXGAIT_SCONE_CASE")
    if not d:
        sys.exit("error: set MJXGAIT_SCONE_CASE to the folder with SCONE's Human0914.osim")
    return Path(d) / name


def opensim_model():
    import opensim as osim
    osim.Logger.setLevelString("error")
    m = osim.Model(str(case_file("Human0914.osim")))
    s = m.initSystem()
    return osim, m, s


def opensim_contact(qpos: dict, qvel: dict) -> dict:
    """OpenSim's foot forces [N] (ground on foot, x forward, y up) and sphere depths [mm]."""
    osim, m, s = opensim_model()
    cs = m.getCoordinateSet()
    for k, v in qpos.items():
        cs.get(OS_COORD[k]).setValue(s, float(v), False)
    for k, v in qvel.items():
        cs.get(OS_COORD[k]).setSpeedValue(s, float(v))
    m.assemble(s) if False else None
    m.realizeDynamics(s)
    out = {}
    for f in ("foot_r", "foot_l"):
        hc = osim.HuntCrossleyForce.safeDownCast(m.getForceSet().get(f))
        r = hc.getRecordValues(s)
        out[f] = [-r.get(i) for i in range(3)]     # record: force on the first body (ground) -> on the foot
    depth = {}
    for n, (b, loc) in SPHERES.items():
        p = m.getBodySet().get(b).findStationLocationInGround(s, osim.Vec3(*loc))
        depth[n] = 1000 * (R - p.get(1))
    out["depth_mm"] = depth
    out["total_norm_bw"] = float(sum(np.linalg.norm(out[f]) for f in ("foot_r", "foot_l")) /
                                 (m.getTotalMass(s) * 9.80665))
    return out


def mujoco_contact(gm, d) -> dict:
    import mujoco
    m = gm.mj_model
    feet = {int(g): n for g, n in zip(gm.foot_geoms, ("heel_r", "toe_r", "heel_l", "toe_l"))}
    per, depth = {n: np.zeros(3) for n in feet.values()}, {n: 0.0 for n in feet.values()}
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g = c.geom1 if c.geom1 in feet else c.geom2
        if g not in feet:
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        frame = c.frame.reshape(3, 3)                 # rows: normal, tangent 1, tangent 2 (world)
        fw = f6[:3] @ frame                            # world force on geom2 (the sphere: floor is geom1)
        per[feet[g]] += fw if c.geom2 == g else -fw
        depth[feet[g]] = -1000 * c.dist
    out = {"foot_r": list(per["heel_r"] + per["toe_r"]), "foot_l": list(per["heel_l"] + per["toe_l"]),
           "depth_mm": depth, "per_sphere": {k: list(v) for k, v in per.items()}}
    out["total_norm_bw"] = float(sum(np.linalg.norm(v) for v in per.values()) / gm.body_weight)
    # x forward, z up -> report (x, up, lateral) like OpenSim
    for f in ("foot_r", "foot_l"):
        x, y, z = out[f]
        out[f] = [x, z, y]
    return out


def contact() -> dict:
    import mujoco
    from mjxgait.body import init_state, sim
    from mjxgait.body import model as mdl
    gm = mdl.load_model("h0914")
    m = gm.mj_model
    names = [m.joint(i).name for i in range(m.njnt)]
    res = {}
    d = mujoco.MjData(m)
    d.qpos[:] = gm.standing_qpos()
    mujoco.mj_forward(m, d)
    q = {n: float(d.qpos[m.jnt_qposadr[i]]) for i, n in enumerate(names)}
    res["stand_keyframe"] = {"qpos": q, "opensim": opensim_contact(q, {}), "mujoco": mujoco_contact(gm, d),
                             "mujoco_touch_bw": list(d.sensordata[:4] / gm.body_weight)}
    cfg = sim.SimConfig(init_state=init_state.InitState.load(ROOT / "sweeps/init_states/scone_gait10.json"))
    d = init_state.init_state_mjdata(gm, cfg)
    q = {n: float(d.qpos[m.jnt_qposadr[i]]) for i, n in enumerate(names)}
    v = {n: float(d.qvel[m.jnt_dofadr[i]]) for i, n in enumerate(names)}
    res["scone_init_state"] = {"qpos": q, "opensim": opensim_contact(q, v), "mujoco": mujoco_contact(gm, d)}
    # a held stand: MuJoCo's mean forces over the last second of 3 s with the joints held
    return res


def _mtu_trajectory(gm, run: Path, muscle: str, t0: float, t1: float):
    """(t, l_MT, activation) at 1 ms of ``muscle`` from a run's recorded qpos / activation."""
    import mujoco
    from mjxgait.core.types import MUSCLE_NAMES
    z = np.load(run / "trajectory.npz")
    t, qpos, act = z["t"], z["qpos"], z["activation"]
    m = gm.mj_model
    d = mujoco.MjData(m)
    i = MUSCLE_NAMES.index(muscle)
    ten = m.actuator_trnid[gm.muscle_actuator_ids[i], 0]
    k = (t >= t0) & (t <= t1)
    lmt = []
    for q in qpos[k]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_tendon(m, d)
        lmt.append(d.ten_length[ten])
    tt = np.arange(0.0, t[k][-1] - t[k][0], 0.001)
    return tt, np.interp(tt, t[k] - t[k][0], lmt), np.interp(tt, t[k] - t[k][0], act[k, i])


def run_millard(muscle: str, t, lmt, act) -> dict:
    """OpenSim 4.6's Millard2012EquilibriumMuscle with the file's properties (curves, fibre
    damping 0.1, elastic tendon), activation = the prescribed excitation, on a prescribed
    slider MTU length (the machinery of mjxgait.benchmarks.opensim_muscle)."""
    from mjxgait.benchmarks.opensim_muscle import _linear, slider_rig
    osim, src, _ = opensim_model()
    f = osim.Millard2012EquilibriumMuscle.safeDownCast(src.getMuscles().get(muscle))
    m, body, coord = slider_rig(osim)
    mus = osim.Millard2012EquilibriumMuscle("mus", f.get_max_isometric_force(), f.get_optimal_fiber_length(),
                                            f.get_tendon_slack_length(), f.get_pennation_angle_at_optimal())
    mus.set_max_contraction_velocity(f.get_max_contraction_velocity())
    mus.set_fiber_damping(f.get_fiber_damping())
    mus.set_minimum_activation(f.get_minimum_activation())
    mus.set_ActiveForceLengthCurve(f.getActiveForceLengthCurve())
    mus.set_ForceVelocityCurve(f.getForceVelocityCurve())
    mus.set_FiberForceLengthCurve(f.getFiberForceLengthCurve())
    mus.set_TendonForceLengthCurve(f.getTendonForceLengthCurve())
    mus.set_ignore_activation_dynamics(True)
    mus.set_ignore_tendon_compliance(False)
    mus.addNewPathPoint("origin", m.getGround(), osim.Vec3(0))
    mus.addNewPathPoint("insertion", body, osim.Vec3(0))
    m.addForce(mus)
    coord.setPrescribedFunction(_linear(osim, t, lmt))
    coord.setDefaultIsPrescribed(True)
    coord.setDefaultValue(float(lmt[0]))
    ctrl = osim.PrescribedController()
    ctrl.addActuator(mus)
    ctrl.prescribeControlForActuator("mus", _linear(osim, t, act))
    m.addController(ctrl)
    s = m.initSystem()
    m.equilibrateMuscles(s)
    mgr = osim.Manager(m)
    mgr.setIntegratorAccuracy(1e-6)
    mgr.setIntegratorMaximumStepSize(0.001)
    mgr.initialize(s)
    force, fib = [], []
    for k, tk in enumerate(t):
        if k:
            s = mgr.integrate(float(tk))
        m.realizeDynamics(s)
        force.append(mus.getTendonForce(s))
        fib.append(mus.getFiberLength(s))
    return {"force": np.asarray(force), "fiber_length": np.asarray(fib),
            "fmax": f.get_max_isometric_force(), "lopt": f.get_optimal_fiber_length()}


def muscle(run: str, t0: str = "4.0", t1: str = "6.0") -> dict:
    """Each of the 7 right-leg muscles on its MTU length and activation over [t0, t1] of
    ``run`` (a simulate folder of scone_gait10): OpenSim's Millard2012Equilibrium against
    our compliant muscle (mjxgait.body.muscle.Compliant, the config's fibre damping 0.1)."""
    from mjxgait.benchmarks.opensim_muscle import Case, run_ours
    from mjxgait.body import model as mdl
    from mjxgait.body import muscle as msl
    from mjxgait.core.types import MUSCLE_NAMES
    gm = mdl.load_model("h0914", muscle_model="compliant", fiber_damping=0.1)
    out = {}
    for name in ("hamstrings_r", "glut_max_r", "iliopsoas_r", "vasti_r", "gastroc_r", "soleus_r", "tib_ant_r"):
        t, lmt, act = _mtu_trajectory(gm, Path(run), name, float(t0), float(t1))
        j = list(gm.compliant).index(MUSCLE_NAMES.index(name))
        p = msl.MuscleParams(*(np.asarray(x)[j:j + 1] for x in gm.muscle_params))
        ours = run_ours(p, Case("gait", name, t, lmt, act))
        os_ = run_millard(name, t, lmt, act)
        k = t >= 0.05
        fmax = os_["fmax"]
        df = ours["force"][k] - os_["force"][k]
        out[name] = {"force_rms_fmax": float(np.sqrt(np.mean(df ** 2)) / fmax),
                     "force_max_abs_diff_fmax": float(np.max(np.abs(df)) / fmax),
                     "peak_force_ours_n": float(np.max(ours["force"][k])),
                     "peak_force_millard_n": float(np.max(os_["force"][k])),
                     "mean_force_ours_n": float(np.mean(ours["force"][k])),
                     "mean_force_millard_n": float(np.mean(os_["force"][k])),
                     "fiber_rms_lopt": float(np.sqrt(np.mean((ours["fiber_length"][k] - os_["fiber_length"][k]) ** 2))
                                             / os_["lopt"])}
        print(name, out[name], file=sys.stderr)
    return out


# the case's reflexes, from config.scone (not from mjxgait.spinal.scone_gait): mask, kind,
# target, source, keys given, constants
CONFIG_REFLEXES = [
    ("S11111", "M", "tib_ant", "", ("KL", "L0"), {}), ("S11111", "M", "tib_ant", "soleus", ("KF",), {}),
    ("S00111", "M", "soleus", "", ("KF",), {}), ("S00111", "M", "gastroc", "", ("KF",), {}),
    ("S00011", "C", "vasti", "", ("KF", "C0", "pos_max"), {}),
    ("S00011", "D", "hamstrings", "pelvis_tilt", ("KP", "KV", "C0"), {"P0": -0.105}),
    ("S00011", "D", "glut_max", "pelvis_tilt", ("KP", "KV", "C0"), {"P0": -0.105}),
    ("S00011", "D", "iliopsoas", "pelvis_tilt", ("KP", "KV", "C0"), {"P0": -0.105}),
    ("S00100", "M", "iliopsoas", "", ("C0",), {}), ("S00100", "M", "glut_max", "", ("C0",), {}),
    ("S11000", "M", "iliopsoas", "", ("KL", "L0"), {}),
    ("S11000", "D", "iliopsoas", "pelvis_tilt", ("P0", "KP", "KV"), {}),
    ("S11000", "M", "iliopsoas", "hamstrings", ("KL", "L0"), {}),
    ("S11000", "M", "hamstrings", "", ("KF",), {}), ("S11000", "M", "glut_max", "", ("KF",), {}),
]


def reflex() -> dict:
    """Each reflex of the case on one recorded SCONE state: row 0 of InitStateGait10.sto
    (its <muscle>.L / .V / .F sensor columns, pelvis_tilt, knee_angle and their speeds; all
    delays read this one frame, as SCONE's buffer does at t = 0), with the .par's values:
    mjxgait's SconeGaitController.reflex_outputs against the formulas of SCONE's
    MuscleReflex / ConditionalMuscleReflex / DofReflex written out here from config.scone."""
    import jax.numpy as jnp
    from mjxgait import build_experiment, load_config
    from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES, Sensors
    from mjxgait.core.par_file import load_par
    lines = case_file("InitStateGait10.sto").read_text().splitlines()
    h = lines.index("endheader")
    sto = dict(zip(lines[h + 1].split("\t"), (float(x) for x in lines[h + 2].split("\t"))))
    par = {ln.split()[0]: float(ln.split()[1]) for ln in case_file("2846_0.518_0.517.par").read_text().splitlines()
           if ln.strip()}
    ex = build_experiment(load_config("scone_gait10"))
    ctrl = ex.ctrl
    get = lambda m, q: sto.get(f"{m}.{q}", 0.0)                     # noqa: E731  (absent muscles: 0)
    L = np.array([get(m, "L") for m in MUSCLE_NAMES])
    V = np.array([get(m, "V") for m in MUSCLE_NAMES])
    F = np.array([get(m, "F") for m in MUSCLE_NAMES])
    osj = {"hip_r": "hip_flexion_r", "knee_r": "knee_angle_r", "ankle_r": "ankle_angle_r",
           "hip_l": "hip_flexion_l", "knee_l": "knee_angle_l", "ankle_l": "ankle_angle_l"}
    ja = np.array([sto[osj[j]] for j in JOINT_NAMES])
    jv = np.array([sto[osj[j] + "_u"] for j in JOINT_NAMES])
    z2 = np.zeros(2)
    sens = Sensors(L, V, F, z2, z2, -sto["pelvis_tilt"], -sto["pelvis_tilt_u"], ja, jv, z2, z2)
    from mjxgait.spinal.scone_gait import sensor_vector
    frame = sensor_vector(sens)
    buf = jnp.broadcast_to(frame, (ctrl.depth, frame.shape[0]))
    theta = load_par(ex.spec, case_file("2846_0.518_0.517.par"))
    q = ex.spec.view(jnp.asarray(ex.expand(jnp.asarray(theta)), jnp.float32))
    out, worst = [], 0.0
    for r, (mask, kind, tgt, src, keys, const) in zip(ctrl.reflexes, CONFIG_REFLEXES):
        assert (r.group, r.target) == (mask, tgt), (r.group, r.target, mask, tgt)
        ours = np.asarray(ctrl.reflex_outputs(q, r, buf), float)
        base = f"{mask}.{tgt}" + (f"-{src}" if src else "")
        v = {**{"KL": 0.0, "L0": 1.0, "KV": 0.0, "V0": 0.0, "KF": 0.0, "F0": 0.0, "C0": 0.0, "P0": 0.0, "KP": 0.0},
             **const, **{k: par[f"{base}.{k}" if k != "pos_max" else f"{base}-knee_angle.pos_max"] for k in keys}}
        ref = []
        for side in "rl":
            if kind == "D":
                ref.append(v["C0"] + v["KP"] * (v["P0"] - sto["pelvis_tilt"]) + v["KV"] * (0.0 - sto["pelvis_tilt_u"]))
                continue
            m = f"{src or tgt}_{side}"
            u = v["KL"] * (get(m, "L") - v["L0"]) + max(v["KV"] * (get(m, "V") - v["V0"]), 0.0) \
                + v["KF"] * (get(m, "F") - v["F0"])
            if kind == "C":
                qk, dq = sto[f"knee_angle_{side}"], sto[f"knee_angle_{side}_u"]
                if qk > v["pos_max"] and dq >= 0:       # outside above, moving further out
                    u = 0.0
            ref.append(v["C0"] + u)
        d = float(np.max(np.abs(ours - np.asarray(ref))))
        worst = max(worst, d)
        out.append({"reflex": f"{base} ({r.kind}, {r.delay * 1000:g} ms)", "ours": list(ours), "scone_formula": ref,
                    "max_abs_diff": d})
    return {"state": "InitStateGait10.sto row 0 (t = 2.25 s)", "reflexes": out, "max_abs_diff": worst}


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "contact"
    out = {"contact": contact, "muscle": muscle, "reflex": reflex}[what](*sys.argv[2:])
    print(json.dumps(out, indent=1, default=float))
