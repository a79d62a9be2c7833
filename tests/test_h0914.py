"""models/h0914.xml (scripts/build_h0914.py, from SCONE's Human0914.osim) against OpenSim.

The reference is ``tests/data/h0914_opensim.json``: numbers that opensim 4.6 computed from
SCONE's ``Human0914.osim`` (opensim-org/SCONE regression case f0914m.GH2010v7.S10CW.D10,
commit 83d81e6c; the file's source and licence are recorded in it), written by
``scripts/build_h0914.py``. Neither opensim nor SCONE's files are needed here; the last
test re-derives the reference with opensim when ``$MJXGAIT_SCONE_CASE`` holds the .osim.

MuJoCo side: C API only (mj_kinematics / mj_tendon / mj_fullM, a 1-s standing run), no JAX
rollout. Moment arm = -d(ten_length)/dq by central differences (h = 1e-6 rad), the same
convention as OpenSim's computeMomentArm.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TABLE = REPO / "tests" / "data" / "h0914_opensim.json"
MODEL = REPO / "models" / "h0914.xml"
RMS_TOL = 0.01            # [m] the issue: every moment arm within 1 cm RMS of OpenSim
SIGN_MIN = 0.003          # [m] sign compared where |OpenSim arm| > 3 mm
JOINT = {"hip_flexion": "hip", "knee_angle": "knee", "ankle_angle": "ankle"}
COORD_TO_JOINT = {"pelvis_tilt": "pelvis_tilt", "pelvis_tx": "pelvis_tx", "pelvis_ty": "pelvis_tz",
                  **{f"{c}_{s}": f"{j}_{s}" for c, j in JOINT.items() for s in "rl"}}
R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])     # OpenSim (x, y, z) -> MuJoCo (x, -z, y)
HOSTS = {"pelvis": ["pelvis"], "torso": ["torso"], **{f"{b}_{s}": [f"{b}_{s}"] for b in ("femur", "tibia", "toes")
                                                       for s in "rl"},
         **{f"calcn_{s}": [f"talus_{s}", f"calcn_{s}"] for s in "rl"}}   # MuJoCo body: OpenSim bodies


@pytest.fixture(scope="module")
def ref():
    return json.loads(TABLE.read_text())


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODEL))


def _lengths(m, d, tendon, qpos):
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_tendon(m, d)
    return d.ten_length[tendon] if np.ndim(tendon) == 0 else d.ten_length[np.asarray(tendon)].copy()


def mujoco_table(m, mname: str, t: dict):
    """MuJoCo length and moment arms of tendon ``mname`` on OpenSim's grid ``t`` (same
    shape as t['length'] / t['moment_arm']), plus the largest |arm| about the leg's other joints."""
    d = mujoco.MjData(m)
    side = mname[-1]
    tid = m.tendon(mname).id
    adr = {c: m.jnt_qposadr[m.joint(f"{j}_{side}").id] for c, j in JOINT.items()}
    axes = [np.radians(g) for g in t["grid_deg"]]
    shape = tuple(len(a) for a in axes)
    L = np.zeros(shape)
    arm = np.zeros(shape + (len(axes),))
    other = 0.0
    h = 1e-6
    for idx in np.ndindex(*shape):
        q = np.zeros(m.nq)
        for c, a, i in zip(t["coords"], axes, idx):
            q[adr[c]] = a[i]
        L[idx] = _lengths(m, d, tid, q)
        for c in JOINT:
            e = np.zeros(m.nq)
            e[adr[c]] = h
            a_ = -(_lengths(m, d, tid, q + e) - _lengths(m, d, tid, q - e)) / (2 * h)
            if c in t["coords"]:
                arm[idx + (t["coords"].index(c),)] = a_
            else:
                other = max(other, abs(a_))
    return L, arm, other


@pytest.fixture(scope="module")
def compared(model, ref):
    out = {}
    for key in ("tables", "tables_left"):
        for mname, t in ref[key].items():
            L, arm, other = mujoco_table(model, mname, t)
            out[mname] = dict(t=t, L=L, arm=arm, other=other, L0=np.array(t["length"]), arm0=np.array(t["moment_arm"]))
    return out


def _rms(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def test_reference_is_opensim_on_scone_human0914(ref):
    assert ref["opensim_version"].startswith("4.6")
    src = ref["source"]
    assert "Human0914.osim" in src and "opensim-org/SCONE" in src and "83d81e6cfcab13a8c71c3e52786e843496d22a2c" in src
    assert "CC-BY 3.0" in src
    assert set(ref["tables"]) == {f"{m}_r" for m in ("hamstrings", "glut_max", "iliopsoas", "vasti", "gastroc",
                                                      "soleus", "tib_ant")}
    assert all(v["type"] == "Millard2012EquilibriumMuscle" for v in ref["muscles"].values())
    # anatomy the table must show: hip flexor/extensor, knee extensor, ankle plantar/dorsiflexor
    t = ref["tables"]
    assert np.all(np.array(t["iliopsoas_r"]["moment_arm"]) > 0) and np.all(np.array(t["glut_max_r"]["moment_arm"]) < 0)
    assert np.all(np.array(t["vasti_r"]["moment_arm"]) > 0) and np.all(np.array(t["soleus_r"]["moment_arm"]) < 0)
    assert np.all(np.array(t["tib_ant_r"]["moment_arm"]) > 0)


def test_moment_arms_within_1cm_rms(compared):
    """Every muscle, both legs, about every DoF it spans: OpenSim's sign where |arm| > 3 mm
    and <= 1 cm RMS over the grid; ~0 about the DoFs it does not span (as in OpenSim)."""
    worst = {}
    for mname, r in compared.items():
        assert r["t"]["max_abs_arm_unspanned"] < 1e-9
        assert r["other"] < 1e-6, (mname, r["other"])
        for j, c in enumerate(r["t"]["coords"]):
            o, a = r["arm0"][..., j], r["arm"][..., j]
            big = np.abs(o) > SIGN_MIN
            assert np.all(np.sign(a[big]) == np.sign(o[big])), (mname, c)
            err = _rms(a, o)
            worst[(mname, c)] = err
            assert err < RMS_TOL, (mname, c, err)
    assert len(worst) == 2 * 9       # per leg: hamstrings, gastroc (2 each) + 5 one-joint muscles
    print("moment-arm RMS [cm]:", {f"{m}/{c}": round(v * 100, 3) for (m, c), v in sorted(worst.items())})


def test_knee_extensor_and_conditional_paths_close(compared):
    """The paths with OpenSim conditional/moving points (fitted stand-ins, README) stay well
    inside the bound: vasti <= 0.3 cm, gastroc and iliopsoas <= 0.15 cm RMS (right leg)."""
    bound = {("vasti_r", "knee_angle"): 0.003, ("gastroc_r", "knee_angle"): 0.0015,
             ("iliopsoas_r", "hip_flexion"): 0.0015}
    for (mname, c), b in bound.items():
        r = compared[mname]
        j = r["t"]["coords"].index(c)
        assert _rms(r["arm"][..., j], r["arm0"][..., j]) < b, (mname, c)


def test_musculotendon_lengths(compared):
    """Musculotendon lengths (the compliant muscle's input) within 0.3 cm RMS of OpenSim's;
    the tendon slack lengths are OpenSim's, unchanged, so fibre lengths agree to that."""
    for mname, r in compared.items():
        assert _rms(r["L"], r["L0"]) < 0.003, (mname, _rms(r["L"], r["L0"]))


def _full_inertia(m, b):
    q = m.body_iquat[b]
    Rq = np.zeros(9)
    mujoco.mju_quat2Mat(Rq, q)
    Rq = Rq.reshape(3, 3)
    return Rq @ np.diag(m.body_inertia[b]) @ Rq.T


def test_segment_masses_and_inertias_equal(model, ref):
    """Each MuJoCo body's mass and inertia about its COM = OpenSim's (calcn = talus + calcn,
    welded subtalar joint, combined by the parallel-axis theorem); COM positions at the zero
    pose within the knee-pivot approximation (3 mm)."""
    m, B = model, ref["bodies"]
    assert float(np.sum(m.body_mass)) == pytest.approx(ref["total_mass"], abs=1e-9)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    for body, parts in HOSTS.items():
        b = m.body(body).id
        mass = sum(B[p]["mass"] for p in parts)
        assert m.body_mass[b] == pytest.approx(mass, rel=1e-9), body
        coms = [R @ np.array(B[p]["com_in_ground_zero_pose"]) for p in parts]
        com = sum(B[p]["mass"] * x for p, x in zip(parts, coms)) / mass
        I = np.zeros((3, 3))
        for p, x in zip(parts, coms):
            (ixx, iyy, izz), (ixy, ixz, iyz) = B[p]["inertia_moments"], B[p]["inertia_products"]
            Io = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            dx = x - com
            I += R @ Io @ R.T + B[p]["mass"] * (dx @ dx * np.eye(3) - np.outer(dx, dx))
        # all frames are aligned with the world at the zero pose (no joint rotations)
        np.testing.assert_allclose(_full_inertia(m, b), I, atol=1e-9, err_msg=body)
        # OpenSim's pelvis sits 0.02 m to the right (ground_pelvis translation3): MuJoCo y = -0.02
        tol = 1e-9 if body in ("pelvis", "torso", "femur_r", "femur_l") else 3e-3
        np.testing.assert_allclose(d.xipos[b], com, atol=tol, err_msg=body)


def _armature(m):
    return np.array([m.dof_armature[i] for i in range(m.nv)])


def test_mass_matrix_matches_opensim(model, ref):
    """Joint-space mass matrix (mj_fullM minus the numerical armature) at four poses vs
    OpenSim's (from kinetic energies), each entry relative to sqrt(M_ii M_jj): within 0.5 %
    except the knee rows, within 5 %: OpenSim's tibia translates with the knee angle (its
    instantaneous centre moves), MuJoCo's knee is one fixed pivot (fitted over -120..0 deg):
    the knee diagonal is 4.6 % low at full extension and 3.4 % high at 110 deg flexion."""
    m = model
    d = mujoco.MjData(m)
    names = ref["coordinates"]
    dof = [m.jnt_dofadr[m.joint(COORD_TO_JOINT[n]).id] for n in names]
    qadr = [m.jnt_qposadr[m.joint(COORD_TO_JOINT[n]).id] for n in names]
    knee = np.array(["knee" in n for n in names])
    knee_rows = knee[:, None] | knee[None, :]
    worst = {True: 0.0, False: 0.0}
    for pose, v in ref["mass_matrix"].items():
        q = np.zeros(m.nq)
        for n, a in zip(names, qadr):
            q[a] = math.radians(v["deg"].get(n, 0.0)) if n not in ("pelvis_tx", "pelvis_ty") else 0.0
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        M -= np.diag(m.dof_armature)
        Mo = np.array(v["M"])
        rel = np.abs(M[np.ix_(dof, dof)] - Mo) / np.sqrt(np.outer(np.diag(Mo), np.diag(Mo)))
        for k in (True, False):
            worst[k] = max(worst[k], float(rel[knee_rows == k].max()))
    assert worst[False] < 0.005 and worst[True] < 0.05, worst
    print(f"mass matrix: largest |dM_ij| / sqrt(M_ii M_jj): {worst[False]:.2e} (knee rows: {worst[True]:.2e})")


def _static_row_forces(m, d, rows):
    """Sum of the rows' forces at zero constraint acceleration, aref / R (spring + damper)."""
    return float(sum(d.efc_aref[i] / d.efc_R[i] for i in rows))


def test_contact_is_the_hunt_crossley_law_linearised(model, ref):
    """OpenSim's Hunt-Crossley law (reference rows) is F = a d^1.5 (1 + 1.5 c v); each MuJoCo
    sphere is its secant spring at W/2 per sphere (single-support flat foot) and the damper
    1.5 c F there. Measured on the compiled contact rows at the stand pose: sum over the 4
    pyramid edges of aref / R (the force at zero constraint acceleration) = K depth + B v."""
    m = model
    hc = ref["hunt_crossley"]
    r, E, c = hc["radius"], hc["stiffness"], hc["dissipation"]
    a = 4.0 / 3.0 * math.sqrt(r) * E / 2 ** 1.5
    for d_, v, f in hc["rows"]:
        assert f == pytest.approx(a * d_ ** 1.5 * (1 + 1.5 * c * v), rel=1e-9)
    F = 0.5 * ref["total_mass"] * 9.80665
    K0, B0 = F / (F / a) ** (2 / 3), 1.5 * c * F
    d = mujoco.MjData(m)
    vz = -0.1                                               # [m/s] body moving down
    for qv in (0.0, vz):
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        d.qvel[m.jnt_dofadr[m.joint("pelvis_tz").id]] = qv
        mujoco.mj_forward(m, d)
        assert d.ncon == 4
        for ci in range(d.ncon):
            con = d.contact[ci]
            name = m.geom(con.geom2 if m.geom(con.geom1).name == "floor" else con.geom1).name
            rows = range(con.efc_address, con.efc_address + 4)
            f = _static_row_forces(m, d, rows)
            if qv == 0.0:
                assert f == pytest.approx(K0 * -con.dist, rel=1e-6), name
            else:
                f0 = K0 * -con.dist
                assert f - f0 == pytest.approx(B0 * -vz, rel=1e-3), name
    for name in ("heel_r", "toe_r", "heel_l", "toe_l"):
        g = m.geom(name).id
        assert m.geom_size[g][0] == pytest.approx(r)
        assert m.geom_friction[g][0] == pytest.approx(hc["static_friction"])
        assert m.geom_priority[g] > m.geom_priority[m.geom("floor").id]     # the sphere's parameters win


def test_knee_limit_is_the_coordinate_limit_force(model, ref):
    """KneeLimit_r/l (OpenSim rows: 2 N m/deg beyond -120..-5 deg, 0.2 N m s/deg there) = the
    knee's MuJoCo limit range and its direct solreflimit, measured on the compiled limit row
    (aref / R) 1 deg beyond the upper limit, at rest and moving further in at 1 rad/s."""
    m = model
    rows = {(a, v): t for a, v, t in ref["knee_limit_torque"]["r"]}
    assert rows[(-30, 0)] == 0 and rows[(-30, 1)] == 0 and rows[(-5, 0)] == 0
    d = mujoco.MjData(m)
    for side in "rl":
        j = m.joint(f"knee_{side}").id
        assert m.jnt_limited[j]
        np.testing.assert_allclose(np.degrees(m.jnt_range[j]), [-120, -5], atol=1e-6)
        for v in (0, 1):
            mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
            d.qpos[m.jnt_qposadr[j]] = np.radians(-4.0)
            d.qvel[m.jnt_dofadr[j]] = v
            mujoco.mj_forward(m, d)
            lim = [i for i in range(d.nefc) if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
                   and d.efc_id[i] == j]
            assert len(lim) == 1
            # MuJoCo's limit force pushes the knee back (torque -f on knee_angle); OpenSim's torque
            assert -_static_row_forces(m, d, lim) == pytest.approx(rows[(-4, v)], rel=1e-4), (side, v)
    for jn in ("hip_r", "hip_l", "ankle_r", "ankle_l"):       # OpenSim: unclamped, no limit force
        assert not m.jnt_limited[m.joint(jn).id]


def test_stands_on_its_contact_springs(ref):
    """Joints held stiff (muscles off), from the keyframe (COM over the sphere centroid), 3 s:
    the four spheres stay loaded and carry the body weight (mean over the last second, 1 %),
    they sink as the linear springs say (mean depth W / (4 K), 10 %), and the body rocks on
    its soft soles without tipping (pelvis tilt within 0.1 rad of the keyframe's)."""
    m = mujoco.MjModel.from_xml_path(str(MODEL))
    for jn in ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l"):
        j = m.joint(jn).id
        m.jnt_stiffness[j] = 2e4
        m.dof_damping[m.jnt_dofadr[j]] = 200.0
    key = m.key("stand").id
    m.qpos_spring[:] = m.key_qpos[key]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, key)
    names = ("heel_r", "toe_r", "heel_l", "toe_l")
    sadr = [m.sensor_adr[m.sensor(n).id] for n in names]
    gid = [m.geom(n).id for n in names]
    tilt = m.jnt_qposadr[m.joint("pelvis_tilt").id]
    touch, depth, dtilt = [], [], 0.0
    for i in range(3000):
        mujoco.mj_step(m, d)
        dtilt = max(dtilt, abs(d.qpos[tilt] - m.key_qpos[key][tilt]))
        if i >= 2000:
            touch.append(d.sensordata[sadr].copy())
            depth.append(np.mean([m.geom_size[g][0] - d.geom_xpos[g][2] for g in gid]))
    touch = np.array(touch)
    W = float(np.sum(m.body_mass)) * -m.opt.gravity[2]
    assert touch.min() > 0.1 * W / 4, touch.min(0)
    assert touch.sum(1).mean() == pytest.approx(W, rel=0.01)
    F = 0.5 * ref["total_mass"] * 9.80665
    a = 4.0 / 3.0 * math.sqrt(ref["hunt_crossley"]["radius"]) * ref["hunt_crossley"]["stiffness"] / 2 ** 1.5
    K = F / (F / a) ** (2 / 3)
    assert np.mean(depth) == pytest.approx(W / 4 / K, rel=0.1), (np.mean(depth), W / 4 / K)
    assert dtilt < 0.1, dtilt
    print(f"standing: touch (last s) {np.round(touch.mean(0), 1)} N, sum/W {touch.sum(1).mean() / W:.4f}, "
          f"mean depth {np.mean(depth) * 1e3:.2f} mm (spring: {W / 4 / K * 1e3:.2f}), max |d tilt| {dtilt:.3f} rad")


def test_load_model_rigid_and_compliant(ref):
    """load_model("h0914") works with both muscle models; the 14 muscles carry OpenSim's
    parameters; bifemsh/rect_fem are force-free placeholders with no moment arm."""
    from mjxgait.body.model import load_model
    from mjxgait.core.types import MUSCLE_NAMES
    gm = load_model("h0914")
    m = gm.mj_model
    k = m.numeric("muscle_present").id
    present = m.numeric_data[m.numeric_adr[k]:m.numeric_adr[k] + m.numeric_size[k]]
    for i, n in enumerate(MUSCLE_NAMES):
        base = n.rsplit("_", 1)[0]
        a = gm.muscle_actuator_ids[i]
        if base in ("bifemsh", "rect_fem"):
            assert present[a] == 0 and m.actuator_gainprm[a, 2] == 0
            continue
        o = ref["muscles"][n]
        assert present[a] == 1
        assert gm.fmax[i] == pytest.approx(o["max_isometric_force"], rel=1e-6)
        assert gm.lopt[i] == pytest.approx(o["optimal_fiber_length"], rel=1e-5)
        assert gm.lslack[i] == pytest.approx(o["tendon_slack_length"], rel=1e-5)
        assert gm.pennation[i] == pytest.approx(o["pennation_angle_at_optimal"], rel=1e-6)
        assert gm.vmax[i] == pytest.approx(o["max_contraction_velocity"])
    d = mujoco.MjData(m)
    ph = [m.tendon(n).id for n in ("bifemsh_r", "rect_fem_r", "bifemsh_l", "rect_fem_l")]
    for dq in ([0.0] * 6, [0.3, -0.4, 0.2, -0.2, -0.3, -0.1]):      # constant length: no moment arm
        d.qpos[:] = gm.standing_qpos()
        d.qpos[gm.joint_qpos] += dq
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.ten_length[ph], 0.2, atol=1e-12)
        absent = [i for i, n in enumerate(MUSCLE_NAMES) if n.rsplit("_", 1)[0] in ("bifemsh", "rect_fem")]
        np.testing.assert_allclose(d.actuator_force[gm.muscle_actuator_ids[absent]], 0.0)
    gc = load_model("h0914", muscle_model="compliant")
    assert len(gc.compliant) == len(MUSCLE_NAMES)
    assert gc.muscle_params.tendon_strain[0] == pytest.approx(ref["muscles"]["hamstrings_r"]["tendon_strain_at_one_norm_force"])


@pytest.mark.skipif(not (os.environ.get("MJXGAIT_SCONE_CASE") and
                         (Path(os.environ.get("MJXGAIT_SCONE_CASE", "")) / "Human0914.osim").is_file()),
                    reason="SCONE's Human0914.osim is not here: set MJXGAIT_SCONE_CASE to the folder holding it "
                           "(docs/scone.md); the committed reference JSON is checked instead")
def test_reference_is_reproducible_from_the_osim(ref):
    """With the .osim present: its sha256 is the recorded one and opensim gives the same
    right-leg moment arms (needs opensim)."""
    pytest.importorskip("opensim")
    import hashlib
    import importlib.util
    osim = Path(os.environ["MJXGAIT_SCONE_CASE"]) / "Human0914.osim"
    assert hashlib.sha256(osim.read_bytes()).hexdigest() == ref["osim_sha256"]
    spec = importlib.util.spec_from_file_location("build_h0914", REPO / "scripts" / "build_h0914.py")
    b = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(b)
    c = b.parse_osim(osim)
    t = b.opensim_tables(osim, c, "r")
    for mname, v in ref["tables"].items():
        np.testing.assert_allclose(np.round(t[mname]["moment_arm"], 6), v["moment_arm"], atol=2e-6)
