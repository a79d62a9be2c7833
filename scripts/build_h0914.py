#!/usr/bin/env python
"""Build ``models/h0914.xml`` (planar 9-DoF, 14-muscle MuJoCo/MJX model) from SCONE's
``Human0914.osim`` and record OpenSim's own numbers for ``tests/test_h0914.py``.

Usage::

    python scripts/build_h0914.py [--osim PATH/Human0914.osim] [--out models/h0914.xml]
                                  [--reference tests/data/h0914_opensim.json] [--no-reference]

``--osim`` defaults to ``$MJXGAIT_SCONE_CASE/Human0914.osim``. The file is SCONE's regression
case ``f0914m.GH2010v7.S10CW.D10`` (opensim-org/SCONE, ``resources/unittestdata/
simulation_test/f0914m.GH2010v7.S10CW.D10/Human0914.osim``, last present at commit
83d81e6cfcab13a8c71c3e52786e843496d22a2c; byte-identical to ``scenarios/Tutorials/data/
Human0914.osim`` at 6c8e8e3e). Needs ``opensim`` (pip, 4.6; it reads this OpenSim 3 file) and
scipy. The .osim is read twice: its XML for the structure (bodies, joints, path points,
contact), and through the opensim API for what only OpenSim can evaluate (the knee's
spline kinematics, the moving/conditional path points, the reference numbers).

Frames. OpenSim: x forward, y up, z right. MuJoCo here: x forward, y left, z up, so a point
maps as (x, y, z)_osim -> (x, -z, y)_mjc (a proper rotation); hinge axis (0, -1, 0) = +z_osim
keeps OpenSim's signs (hip flexion > 0, knee flexion < 0, ankle dorsiflexion > 0, pelvis
tilt > 0 = backward). Every MuJoCo body frame sits at its joint centre, as in gait2d.

Derived numbers only; SCONE's files are not copied. See models/README.md ("h0914").
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SIDES = ("r", "l")
MUSCLES_PER_LEG = ("hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem",
                   "vasti", "gastroc", "soleus", "tib_ant")      # mjxgait.core.types order
ABSENT = ("bifemsh", "rect_fem")     # not in Human0914: zero-force placeholders (README)
SCONE_COMMIT = "83d81e6cfcab13a8c71c3e52786e843496d22a2c"
SCONE_PATH = "resources/unittestdata/simulation_test/f0914m.GH2010v7.S10CW.D10/Human0914.osim"

# --- modelling choices (documented in models/README.md, section h0914) -------------------
TIMESTEP = 0.001            # [s] Euler, as gait2d
# [kg m^2] numerical stabiliser (OpenSim has none): the smallest tried (1/4 of gait2d's) with
# which a 0.5-m drop with every rigid muscle fully excited at dt = 1 ms matches an
# armature-free dt = 0.25 ms run (max |qvel| 7.6 vs 7.5 rad/s; armature 0 at 1 ms: 11.0).
# The ankle's is 34 % of the foot's own inertia about the ankle (0.0148 kg m^2).
ARMATURE = {"hip": 0.0025, "knee": 0.0025, "ankle": 0.005}
JOINT_DAMPING = 0.0         # [N m s/rad] OpenSim has none (not needed by the drop test)
KNEE_FIT_DEG = (-120.0, 0.0)   # knee_angle range over which the fixed knee pivot is fitted
# Contact: Hunt-Crossley (Simbody, as OpenSim 4.6 computes it; checked in the reference):
# F = a d^1.5 (1 + 1.5 c d'), a = (4/3) sqrt(R) E / 2^1.5 for two equal materials (E = the
# file's stiffness). MuJoCo's contact is linear here: each sphere a spring K and damper B,
# the secant of the HC law at the single-support flat-foot load (body weight on the two
# spheres of one foot, W/2 each): K = F/d, B = 1.5 c F at that depth.
CONTACT_LOAD_FRACTION = 0.5  # per-sphere load / body weight at the linearisation point
CONTACT_BDT = 1.0            # reference damping b * dt of the contact rows (gait2d_walk)
LIMIT_BDT = 1.0              # same for the knee limit row
TOUCH_MARGIN = 0.01          # [m] touch-sensor site radius = sphere radius + this
MUSCLE_RANGE = (0.5, 1.6)    # normalised fibre-length range of the MuJoCo length mapping
# MuJoCo rigid-muscle curve (only for muscle_model="rigid"): zero-force ends of Millard's
# active force-length curve (OpenSim 4.6 defaults as read from the file: 0.4441, 1.8123),
# fvmax = Millard's max_eccentric_velocity_force_multiplier 1.4, fpmax so that MuJoCo's
# passive curve gives F_max at Millard's strain_at_one_norm_force 0.7 (l = 1.7 l_opt).
RIGID_LMIN, RIGID_LMAX, RIGID_FVMAX = 0.4441, 1.8123, 1.4
STAND = {"hip": 0.0, "knee": -0.1, "ankle": 0.1}   # [rad] keyframe "stand" (feet flat)
PLACEHOLDER = {"lopt": 0.1, "lslack": 0.1, "fmax": 1.0}   # absent muscles (force="0")

# Conditional via point of iliopsoas (psoas_r-P3, pelvic brim, active for hip flexion
# < 45 deg) -> a wrapping cylinder on the pelvis (axis lateral) with a side site in front;
# centre and radius are fitted to OpenSim's musculotendon length (the fit below), starting
# from gait2d_walk's WALK_PSOAS cylinder (same gait10dof18musc path points).
PSOAS_WRAP0 = {"x": -0.0373, "y": -0.0746, "radius": 0.01}
# Conditional via point of gastroc (med_gas-P2, femur, active for knee angle > -45 deg)
# -> a wrapping cylinder on the femur (condyles), fitted the same way.
GASTROC_WRAP0 = {"x": -0.0165, "y": -0.4088, "radius": 0.015}
# vasti: conditional via point P3 (femur, active in deep flexion, knee < -81 deg) and the
# moving tibial point P4 (the patella: a spline of the knee angle in the tibia frame) -> an
# always-active femoral via point and a fixed tibial point, both fitted the same way (a
# femoral wrapping cylinder in addition never touched the fitted path: not used).
WRAP_HALF_LENGTH = 0.03

# Reference grid (degrees): each muscle's table spans only the coordinates it crosses.
GRID_DEG = {"hip_flexion": np.arange(-30.0, 90.1, 5.0),      # 25
            "knee_angle": -np.arange(0.0, 120.1, 5.0),       # 25: 0 .. -120 (flexion < 0)
            "ankle_angle": np.arange(-60.0, 60.1, 5.0)}      # 25
GRID_DEG_LEFT_STEP = 15.0      # coarser table for the left leg (mirror check)
MASS_MATRIX_POSES = {          # name: {coordinate: deg} (others 0) for the mass-matrix check
    "zero": {},
    "stance": {"pelvis_tilt": -5, "hip_flexion_r": 20, "knee_angle_r": -10, "ankle_angle_r": 5,
               "hip_flexion_l": -10, "knee_angle_l": -5, "ankle_angle_l": -5},
    "swing": {"pelvis_tilt": 10, "hip_flexion_r": 40, "knee_angle_r": -60, "ankle_angle_r": -20,
              "hip_flexion_l": -20, "knee_angle_l": -30, "ankle_angle_l": 15},
    "deep": {"hip_flexion_r": 80, "knee_angle_r": -110, "ankle_angle_r": 30,
             "hip_flexion_l": 60, "knee_angle_l": -90, "ankle_angle_l": -40},
}

R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])   # osim -> mjc


def mj(p) -> np.ndarray:
    return R @ np.asarray(p, float)


def fmt(v, nd=6) -> str:
    return " ".join(f"{x:.{nd}g}" if abs(x) > 1e-12 else "0" for x in np.atleast_1d(v))


# --- .osim XML ---------------------------------------------------------------------------
def _vec(el, tag) -> np.ndarray:
    return np.array([float(x) for x in el.findtext(tag).split()])


def _f(el, tag) -> float:
    return float(el.findtext(tag))


def parse_osim(path: Path) -> dict:
    """Bodies (mass, COM, inertia, joint), muscles (type, parameters, path points), contact
    geometry, Hunt-Crossley and coordinate-limit forces of an OpenSim 3 (30000) file."""
    text = Path(path).read_text().replace("HuntCrossleyForce::", "HuntCrossleyForce__")   # '::' is not XML
    model = ET.fromstring(text).find("Model")
    bodies = {}
    for b in model.find("BodySet/objects"):
        name = b.get("name")
        ent = {"mass": _f(b, "mass"), "com": _vec(b, "mass_center"),
               "inertia": np.array([_f(b, f"inertia_{k}") for k in ("xx", "yy", "zz", "xy", "xz", "yz")])}
        jel = b.find("Joint")
        joint = next(iter(jel), None) if jel is not None else None
        if joint is not None:
            coords = [c.get("name") for c in joint.iter("Coordinate")]
            ent["joint"] = {"type": joint.tag, "name": joint.get("name"), "parent": joint.findtext("parent_body"),
                            "pos_in_parent": _vec(joint, "location_in_parent"), "coords": coords,
                            "orient_in_parent": _vec(joint, "orientation_in_parent"),
                            "pos_in_child": _vec(joint, "location"), "orient_in_child": _vec(joint, "orientation"),
                            "ranges": {c.get("name"): tuple(float(x) for x in c.findtext("range").split())
                                       for c in joint.iter("Coordinate")}}
            for k in ("orient_in_parent", "pos_in_child", "orient_in_child"):
                if np.any(ent["joint"][k] != 0):
                    raise ValueError(f"{name}: {k} != 0 is not handled by this converter")
            if joint.tag == "CustomJoint":
                consts = {}
                for ta in joint.iter("TransformAxis"):
                    cst = ta.find("function/Constant/value")
                    if cst is not None:
                        consts[ta.get("name")] = float(cst.text)
                ent["joint"]["constants"] = consts
        bodies[name] = ent
    muscles = {}
    for mus in model.find("ForceSet/objects"):
        if "Muscle" not in mus.tag:
            continue
        pts = []
        for p in mus.find("GeometryPath/PathPointSet/objects"):
            pt = {"kind": p.tag, "name": p.get("name"), "body": p.findtext("body"), "pos": _vec(p, "location")}
            if p.tag == "ConditionalPathPoint":
                pt["range"] = tuple(float(x) for x in p.findtext("range").split())
                pt["coordinate"] = p.findtext("coordinate")
            if p.tag == "MovingPathPoint":
                pt["coordinate"] = p.findtext("x_coordinate")
            pts.append(pt)
        if len(mus.find("GeometryPath/PathWrapSet/objects")):
            raise ValueError(f"{mus.get('name')}: wrapping objects are not handled by this converter")
        muscles[mus.get("name")] = {
            "type": mus.tag, "path": pts,
            **{k: _f(mus, k) for k in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                                       "pennation_angle_at_optimal", "max_contraction_velocity",
                                       "activation_time_constant", "deactivation_time_constant")}}
    hc = {}
    limits = {}
    for f in model.find("ForceSet/objects"):
        if f.tag == "HuntCrossleyForce":
            cp = next(f.iter("HuntCrossleyForce__ContactParameters"))
            hc[f.get("name")] = {"geometry": cp.findtext("geometry").split(),
                                 **{k: _f(cp, k) for k in ("stiffness", "dissipation", "static_friction",
                                                           "dynamic_friction", "viscous_friction")},
                                 "transition_velocity": _f(f, "transition_velocity")}
        elif f.tag == "CoordinateLimitForce":
            limits[f.findtext("coordinate")] = {k: _f(f, k) for k in (
                "upper_stiffness", "upper_limit", "lower_stiffness", "lower_limit", "damping", "transition")}
    spheres, halfspace = {}, None
    for g in model.iter("ContactSphere"):
        spheres[g.get("name")] = {"body": g.findtext("body_name"), "pos": _vec(g, "location"),
                                  "radius": _f(g, "radius"), "orient": _vec(g, "orientation")}
    for g in model.iter("ContactHalfSpace"):
        halfspace = {"name": g.get("name"), "body": g.findtext("body_name"), "pos": _vec(g, "location"),
                     "orient": _vec(g, "orientation")}
    gravity = _vec(model, "gravity")
    return dict(name=model.get("name"), bodies=bodies, muscles=muscles, hc=hc, limits=limits,
                spheres=spheres, halfspace=halfspace, gravity=gravity,
                credits=model.findtext("credits"))


# --- opensim evaluations -------------------------------------------------------------------
def _osim():
    import opensim as osim
    osim.Logger.setLevelString("error")
    return osim


def knee_pivot(osim_path: Path, side: str = "r") -> dict:
    """Fixed knee pivot: the femur point c_f and tibia point c_t that best coincide over
    KNEE_FIT_DEG, i.e. min sum_q |t(q) + R(q) c_t - c_f|^2 with t(q) the tibia origin in the
    femur frame (OpenSim's CustomJoint splines, evaluated by opensim). Planar (x, y)."""
    osim = _osim()
    m = osim.Model(str(osim_path))
    s = m.initSystem()
    knee = m.getCoordinateSet().get(f"knee_angle_{side}")
    fem, tib = m.getBodySet().get(f"femur_{side}"), m.getBodySet().get(f"tibia_{side}")
    qs = np.radians(np.arange(KNEE_FIT_DEG[0], KNEE_FIT_DEG[1] + 1e-9, 2.5))
    A, b = [], []
    t_all = []
    for q in qs:
        knee.setValue(s, float(q), False)
        m.realizePosition(s)
        t = tib.findStationLocationInAnotherFrame(s, osim.Vec3(0, 0, 0), fem).to_numpy()
        t_all.append(t)
        c, sn = math.cos(q), math.sin(q)
        A.append(np.hstack([[[c, -sn], [sn, c]], -np.eye(2)]))
        b.append(-t[:2])
    A, b = np.vstack(A), np.concatenate(b)
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    res = (A @ x - b).reshape(-1, 2)
    z = float(np.mean([t[2] for t in t_all]))
    return {"c_t": np.array([x[0], x[1], 0.0]), "c_f": np.array([x[2], x[3], z]),
            "rms_mm": float(np.sqrt(np.mean(np.sum(res ** 2, 1)))) * 1e3,
            "max_mm": float(np.max(np.linalg.norm(res, axis=1))) * 1e3}


def spanned(c: dict, mname: str) -> list[str]:
    """OpenSim coordinates (without side) a muscle crosses: the joints between its first
    and last path body (planar chain pelvis-femur-tibia-talus/calcn/toes)."""
    seg = {"pelvis": 0, "femur": 1, "tibia": 2, "talus": 3, "calcn": 3, "toes": 3}
    idx = [seg[p["body"].rsplit("_", 1)[0]] for p in c["muscles"][mname]["path"]]
    joints = ["hip_flexion", "knee_angle", "ankle_angle"]
    return joints[min(idx):max(idx)]


def _model_at_zero(osim_path: Path):
    """(model, state, coordinate set) of the .osim with every coordinate at 0 (the file's
    defaults are a gait pose)."""
    m = _osim().Model(str(osim_path))
    s = m.initSystem()
    cs = m.getCoordinateSet()
    for i in range(cs.getSize()):
        cs.get(i).setValue(s, 0.0, False)
    return m, s, cs


def opensim_tables(osim_path: Path, c: dict, side: str = "r", step: float | None = None) -> dict:
    """OpenSim musculotendon lengths and moment arms (computeMomentArm = -dL/dq) of every
    muscle of one leg over the coordinates it spans (GRID_DEG, every other value for the
    two-joint muscles; or a uniform ``step`` [deg]); the other coordinates at 0. Also the
    largest |moment arm| about the coordinates it does not span (must be 0)."""
    m, s, cs = _model_at_zero(osim_path)
    out = {}
    grid = dict(GRID_DEG)
    if step is not None:
        grid = {k: np.arange(v.min(), v.max() + 1e-9, step) for k, v in GRID_DEG.items()}
        grid["knee_angle"] = grid["knee_angle"][::-1]          # 0 .. -120
    coords = {k: cs.get(f"{k}_{side}") for k in GRID_DEG}
    for mname in [n for n in c["muscles"] if n.endswith(f"_{side}")]:
        mu = m.getMuscles().get(mname)
        sp = spanned(c, mname)
        axes = [grid[k] if (len(sp) == 1 or step is not None) else grid[k][::2] for k in sp]
        shape = tuple(len(a) for a in axes)
        L = np.zeros(shape)
        arm = np.zeros(shape + (len(sp),))
        other = 0.0
        for idx in np.ndindex(*shape):
            for k in GRID_DEG:
                coords[k].setValue(s, 0.0, False)
            for k, a, i in zip(sp, axes, idx):
                coords[k].setValue(s, math.radians(float(a[i])), False)
            m.realizePosition(s)
            L[idx] = mu.getLength(s)
            for j, k in enumerate(sp):
                arm[idx + (j,)] = mu.computeMomentArm(s, coords[k])
            for k in GRID_DEG:
                if k not in sp:
                    other = max(other, abs(mu.computeMomentArm(s, coords[k])))
        for k in GRID_DEG:
            coords[k].setValue(s, 0.0, False)
        out[mname] = {"coords": sp, "grid_deg": [a.tolist() for a in axes], "length": L,
                      "moment_arm": arm, "max_abs_arm_unspanned": other}
    return out


def opensim_reference(osim_path: Path, c: dict) -> dict:
    """Everything the test compares, as opensim computes it: per-body mass properties, the
    joint-space mass matrix at MASS_MATRIX_POSES (from kinetic energies), the moment-arm
    tables, the knee limit torque, the Hunt-Crossley law of one sphere (a one-sphere
    OpenSim model with the file's contact parameters) and the muscles as opensim reads them."""
    osim = _osim()
    m = osim.Model(str(osim_path))
    s = m.initSystem()
    ref = {"opensim_version": osim.__version__, "total_mass": m.getTotalMass(s)}
    bodies = {}
    for i in range(m.getBodySet().getSize()):
        b = m.getBodySet().get(i)
        I = b.getInertia()
        bodies[b.getName()] = {"mass": b.getMass(), "com": b.getMassCenter().to_numpy().tolist(),
                               "inertia_moments": I.getMoments().to_numpy().tolist(),
                               "inertia_products": I.getProducts().to_numpy().tolist()}
    ref["bodies"] = bodies
    # frames of the bodies in their parents at the default pose (all coordinates 0)
    cs = m.getCoordinateSet()
    names = [cs.get(i).getName() for i in range(cs.getSize())]
    for n in names:
        cs.get(n).setValue(s, 0.0, False)
        cs.get(n).setSpeedValue(s, 0.0)
    m.realizePosition(s)
    for n, e in bodies.items():
        b = m.getBodySet().get(n) if n != "ground" else None
        e["com_in_ground_zero_pose"] = ([0.0, 0.0, 0.0] if b is None else
                                        b.findStationLocationInGround(s, b.getMassCenter()).to_numpy().tolist())
    ref["coordinates"] = names
    ref["coordinate_ranges"] = {n: [cs.get(n).getRangeMin(), cs.get(n).getRangeMax()] for n in names}
    # mass matrix from kinetic energies: KE(e_i) = M_ii / 2, KE(e_i + e_j) = (M_ii + M_jj + 2 M_ij) / 2
    matter = m.getMatterSubsystem()
    mm = {}
    for pose, vals in MASS_MATRIX_POSES.items():
        for n in names:
            cs.get(n).setValue(s, math.radians(vals.get(n, 0.0)) if n not in ("pelvis_tx", "pelvis_ty") else
                               (0.0 if n == "pelvis_tx" else 1.0), False)
        M = np.zeros((len(names), len(names)))

        def ke(speeds):
            for n in names:
                cs.get(n).setSpeedValue(s, speeds.get(n, 0.0))
            m.realizeVelocity(s)
            return matter.calcKineticEnergy(s)
        for i, a in enumerate(names):
            M[i, i] = 2 * ke({a: 1.0})
        for i, a in enumerate(names):
            for j, b in enumerate(names[:i]):
                M[i, j] = M[j, i] = ke({a: 1.0, b: 1.0}) - 0.5 * (M[i, i] + M[j, j])
        mm[pose] = {"deg": vals, "M": M.tolist()}
    ref["mass_matrix"] = mm
    for n in names:
        cs.get(n).setValue(s, 0.0, False)
        cs.get(n).setSpeedValue(s, 0.0)
    # knee limit torque (CoordinateLimitForce), N m at (deg, rad/s)
    lim = {}
    for side in SIDES:
        f = osim.CoordinateLimitForce.safeDownCast(m.getForceSet().get(f"KneeLimit_{side}"))
        cq = cs.get(f"knee_angle_{side}")
        rows = []
        for deg, v in ((-30, 0), (-5, 0), (-4, 0), (0, 0), (-4, 1), (-4, -1), (-30, 1), (-121, 0), (-125, 0), (-125, 1)):
            cq.setValue(s, math.radians(deg), False)
            cq.setSpeedValue(s, v)
            m.realizeVelocity(s)
            rows.append([deg, v, f.calcLimitForce(s)])
        cq.setValue(s, 0.0, False)
        cq.setSpeedValue(s, 0.0)
        lim[side] = rows
    ref["knee_limit_torque"] = {"columns": ["knee_angle_deg", "speed_rad_s", "torque_Nm"], **lim}
    # muscles as opensim reads them (Millard2012EquilibriumMuscle defaults filled in)
    mus = {}
    for i in range(m.getMuscles().getSize()):
        mu = m.getMuscles().get(i)
        mi = osim.Millard2012EquilibriumMuscle.safeDownCast(mu)
        e = {"type": mu.getConcreteClassName(), "max_isometric_force": mu.getMaxIsometricForce(),
             "optimal_fiber_length": mu.getOptimalFiberLength(), "tendon_slack_length": mu.getTendonSlackLength(),
             "pennation_angle_at_optimal": mu.getPennationAngleAtOptimalFiberLength(),
             "max_contraction_velocity": mu.getMaxContractionVelocity()}
        if mi is not None:
            e.update(fiber_damping=mi.getFiberDamping(), minimum_activation=mi.getMinimumActivation(),
                     activation_time_constant=mi.getActivationTimeConstant(),
                     deactivation_time_constant=mi.getDeactivationTimeConstant(),
                     tendon_strain_at_one_norm_force=mi.getTendonForceLengthCurve().getStrainAtOneNormForce(),
                     passive_strain_at_one_norm_force=mi.getFiberForceLengthCurve().getStrainAtOneNormForce(),
                     active_fl_min=mi.getActiveForceLengthCurve().getMinActiveFiberLength(),
                     active_fl_max=mi.getActiveForceLengthCurve().getMaxActiveFiberLength(),
                     active_fl_minimum_value=mi.getActiveForceLengthCurve().getMinValue(),
                     fv_max_eccentric=mi.getForceVelocityCurve().getMaxEccentricVelocityForceMultiplier(),
                     ignore_tendon_compliance=bool(mi.get_ignore_tendon_compliance()))
        mus[mu.getName()] = e
    ref["muscles"] = mus
    ref["tables"] = opensim_tables(osim_path, c, "r")
    ref["tables_left"] = opensim_tables(osim_path, c, "l", GRID_DEG_LEFT_STEP)
    ref["hunt_crossley"] = hunt_crossley_law(c)
    return ref


def hunt_crossley_law(c: dict) -> dict:
    """Normal force of one r = 0.04 m sphere on the half-space, as opensim computes it, on a
    one-body model (vertical slider) with the file's HuntCrossleyForce parameters."""
    osim = _osim()
    p = next(iter(c["hc"].values()))
    radius = next(iter(c["spheres"].values()))["radius"]
    m = osim.Model()
    b = osim.Body("ball", 1.0, osim.Vec3(0), osim.Inertia(1e-3))
    m.addBody(b)
    j = osim.SliderJoint("slide", m.getGround(), osim.Vec3(0), osim.Vec3(0, 0, math.pi / 2),
                         b, osim.Vec3(0), osim.Vec3(0, 0, math.pi / 2))
    m.addJoint(j)
    m.addContactGeometry(osim.ContactSphere(radius, osim.Vec3(0), b, "sphere"))
    m.addContactGeometry(osim.ContactHalfSpace(osim.Vec3(0), osim.Vec3(0, 0, -math.pi / 2), m.getGround(), "floor"))
    hc = osim.HuntCrossleyForce()
    hc.setName("hc")
    hc.addGeometry("sphere")
    hc.addGeometry("floor")
    hc.setStiffness(p["stiffness"])
    hc.setDissipation(p["dissipation"])
    hc.setStaticFriction(p["static_friction"])
    hc.setDynamicFriction(p["dynamic_friction"])
    hc.setViscousFriction(p["viscous_friction"])
    hc.setTransitionVelocity(p["transition_velocity"])
    m.addForce(hc)
    s = m.initSystem()
    q = m.getCoordinateSet().get(0)
    rows = []
    for d in (0.002, 0.005, 0.01, 0.015, 0.02, 0.03):
        for v in (0.0, 0.5, -0.5):           # v = penetration rate [m/s] (> 0 going in)
            q.setValue(s, radius - d)
            q.setSpeedValue(s, -v)
            m.realizeDynamics(s)
            rec = hc.getRecordValues(s)
            rows.append([d, v, rec.get(1)])
    return {"radius": radius, **p, "columns": ["depth_m", "penetration_rate_m_s", "normal_force_N"], "rows": rows}


# --- MuJoCo model --------------------------------------------------------------------------
class Frames:
    """Host MuJoCo body and offset of every OpenSim body: p_mjc = R (p_osim + offset)."""

    def __init__(self, c: dict, pivot: dict):
        self.host, self.off = {}, {}
        for name in c["bodies"]:
            base, _, side = name.rpartition("_")
            if name in ("ground", "pelvis", "torso"):
                self.host[name], self.off[name] = name, np.zeros(3)
            elif base == "femur":
                self.host[name], self.off[name] = name, np.zeros(3)
            elif base == "tibia":
                self.host[name], self.off[name] = name, -pivot["c_t"] * np.array([1, 1, 0])
            elif base == "talus":
                self.host[name], self.off[name] = f"calcn_{side}", np.zeros(3)
            elif base == "calcn":
                self.host[name], self.off[name] = name, c["bodies"][name]["joint"]["pos_in_parent"].copy()
            elif base == "toes":
                self.host[name], self.off[name] = name, np.zeros(3)
            else:
                raise ValueError(f"unexpected body {name}")

    def local(self, body: str, p) -> np.ndarray:
        return mj(np.asarray(p, float) + self.off[body])


def combined_inertial(c: dict, fr: Frames, names: list[str]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM and full inertia (MuJoCo axes, about the COM) of rigidly joined OpenSim bodies
    expressed in the common host frame (all OpenSim orientations are 0 in this file)."""
    ms = [c["bodies"][n]["mass"] for n in names]
    cs = [fr.local(n, c["bodies"][n]["com"]) for n in names]
    mass = float(sum(ms))
    com = sum(m * x for m, x in zip(ms, cs)) / mass
    I = np.zeros((3, 3))
    for n, m_, x in zip(names, ms, cs):
        ixx, iyy, izz, ixy, ixz, iyz = c["bodies"][n]["inertia"]
        Io = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        d = x - com
        I += R @ Io @ R.T + m_ * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, I


def inertial_xml(c: dict, fr: Frames, names: list[str]) -> str:
    mass, com, I = combined_inertial(c, fr, names)
    if np.allclose(I, np.diag(np.diag(I)), atol=1e-12):
        return f'<inertial pos="{fmt(com)}" mass="{mass:.6g}" diaginertia="{fmt(np.diag(I))}"/>'
    full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    return f'<inertial pos="{fmt(com)}" mass="{mass:.6g}" fullinertia="{fmt(full, 8)}"/>'


def path_sites(c: dict, fr: Frames, geo: dict) -> dict:
    """{host body: [site xml]} and {muscle: [tendon path elements]} of the MuJoCo paths."""
    sites, paths = {}, {}
    for mname, mus in c["muscles"].items():
        spec = geo.get(mname, {})
        elems = []
        for k, p in enumerate(mus["path"]):
            if p["kind"] != "PathPoint":             # conditional / moving point
                pos = spec.get("replace", {}).get(p["name"])
                if pos is None:
                    continue                          # dropped (a wrap stands for it)
            else:
                pos = p["pos"]
            host = fr.host[p["body"]]
            sname = f"{mname}_p{k}"
            sites.setdefault(host, []).append(
                f'<site name="{sname}" pos="{fmt(fr.local(p["body"], pos))}" class="path"/>')
            elems.append(("site", sname))
            for w in spec.get("wraps", ()):
                if w["after"] == p["name"]:
                    elems.append(("wrap", w["name"]))
        paths[mname] = elems
    return sites, paths


def wrap_xml(w: dict) -> list[str]:
    """Wrapping cylinder (axis = the hinge axis, lateral) and its side site."""
    return [f'<geom name="{w["name"]}" type="cylinder" size="{w["radius"]:.6g} {WRAP_HALF_LENGTH:g}" '
            f'pos="{fmt(w["pos"])}" euler="1.5708 0 0" group="3" rgba="0.8 0.2 0.2 0.3"/>',
            f'<site name="{w["name"]}_side" pos="{fmt(w["side"])}"/>']


def geometry_spec(c: dict, fr: Frames, fit: dict) -> dict:
    """Per muscle with conditional/moving points: the fixed points that replace some of them
    (``replace``: OpenSim body-frame positions) and the wrap cylinders (MuJoCo host-frame
    positions) that stand in for the others. ``fit``: the fitted parameters (right leg; the
    left is mirrored). Points neither replaced nor wrapped are dropped."""
    geo = {}
    for side in SIDES:
        sgn = 1.0 if side == "r" else -1.0
        specs = {
            f"iliopsoas_{side}": ("pelvis", "pelvis", fit["iliopsoas"], +1.0, f"psoas_{side}-P2"),
            f"gastroc_{side}": (f"femur_{side}", f"femur_{side}", fit["gastroc"], -1.0, f"med_gas_{side}-P1"),
            f"vasti_{side}": (f"femur_{side}", f"femur_{side}", fit["vasti"], +1.0, f"vas_int_{side}-P2"),
        }
        for mname, (host, osbody, f, front, after) in specs.items():
            spec = {"wraps": []}
            if "radius" in f:
                z = c["bodies"][f"femur_{side}"]["joint"]["pos_in_parent"][2] if host == "pelvis" else 0.0
                pos = fr.local(osbody, [f["x"], f["y"], z])
                side_site = pos + np.array([front * (f["radius"] + 0.02), 0.0, 0.0])
                spec["wraps"].append({"name": f"{mname}_wrap", "radius": f["radius"], "pos": pos, "side": side_site,
                                      "after": after, "host": host})
            if mname.startswith("vasti"):
                p3 = next(p for p in c["muscles"][mname]["path"] if p["kind"] == "ConditionalPathPoint")
                spec["replace"] = {f"vas_int_{side}-P4": np.array([f["p4x"], f["p4y"], f["p4z"] * sgn])}
                if "p3x" in f:           # P3 as an always-active femoral via point
                    spec["replace"][p3["name"]] = np.array([f["p3x"], f["p3y"], p3["pos"][2]])
            geo[mname] = spec
    return geo


def contact_params(c: dict, invweight: dict, body_weight: float, impratio: float = 1.0) -> dict:
    """Per-sphere linear K [N/m], B [N s/m] from the file's Hunt-Crossley law linearised at
    CONTACT_LOAD_FRACTION * body weight, and MuJoCo direct solref/solimp per host body.

    MuJoCo (C and MJX 4.1) gives each of the 4 edge rows of a condim-3 pyramidal contact the
    diagonal A_e = tran (1 + mu^2) 2 mu^2 / impratio (tran = body_invweight0; MJX
    constraint.py ``_efc_contact_pyramidal``). With a direct solref (-S, -D) and constant
    impedance d, a row's force is (aref - a) / R, R = (1 - d)/d A_e, aref = -(D/d) v - (S/d) r,
    so the normal force (the sum of the 4 rows) is K r + B v - m_v a with
    K = 4 S / ((1 - d) A_e), B = 4 D / ((1 - d) A_e), m_v = 4 d / ((1 - d) A_e) (measured in
    MuJoCo C: tests/test_h0914.py). d = the smallest impedance with reference damping
    b = D/d = 1/dt (CONTACT_BDT), as gait2d_walk chooses it."""
    p = next(iter(c["hc"].values()))
    radius = next(iter(c["spheres"].values()))["radius"]
    a = (4.0 / 3.0) * math.sqrt(radius) * p["stiffness"] / 2 ** 1.5   # F = a d^1.5 (two equal materials)
    F = CONTACT_LOAD_FRACTION * body_weight
    depth = (F / a) ** (2.0 / 3.0)
    K = F / depth
    B = 1.5 * p["dissipation"] * F
    mu = p["static_friction"]
    out = {"a": a, "load": F, "depth": depth, "K": K, "B": B, "mu": mu, "bodies": {}}
    for body, inv in invweight.items():
        ae = inv * (1 + mu * mu) * 2 * mu * mu / impratio / 4.0    # A_e / 4 (four rows)
        d = 1.0 / (1.0 + (CONTACT_BDT / TIMESTEP) / (B * ae))    # b = D/d = B (1-d) ae / d = 1/dt
        S, D = K * (1 - d) * ae, B * (1 - d) * ae
        out["bodies"][body] = {"invweight": inv, "d": d, "m_virtual": d / ((1 - d) * ae),
                               "solref": f"{-S:.7g} {-D:.7g}", "solimp": f"{d:.6f} {d:.6f} 0.001 0.5 2"}
    return out


def limit_params(lim: dict, dof_invweight: float) -> dict:
    """Knee limit: CoordinateLimitForce stiffness [N m/deg] and damping [N m s/deg] -> a
    MuJoCo direct solreflimit (one row, diagApprox = dof_invweight0): K = S/((1-d) A),
    B = D/((1-d) A), d with b dt = LIMIT_BDT."""
    K = lim["upper_stiffness"] * 180.0 / math.pi
    B = lim["damping"] * 180.0 / math.pi
    if abs(lim["lower_stiffness"] - lim["upper_stiffness"]) > 1e-12:
        raise ValueError("knee limit: different upper/lower stiffness not handled")
    A = dof_invweight
    d = 1.0 / (1.0 + (LIMIT_BDT / TIMESTEP) / (B * A))
    S, D = K * (1 - d) * A, B * (1 - d) * A
    return {"K": K, "B": B, "d": d, "I_virtual": d / ((1 - d) * A),
            "range": (math.radians(lim["lower_limit"]), math.radians(lim["upper_limit"])),
            "solref": f"{-S:.7g} {-D:.7g}", "solimp": f"{d:.6f} {d:.6f} 0.001 0.5 2"}


def build_xml(c: dict, fr: Frames, pivot: dict, fit: dict, contact: dict | None, knee: dict | None,
              keyframe: str = "", src_note: str = "") -> str:
    geo = geometry_spec(c, fr, fit)
    sites, paths = path_sites(c, fr, geo)
    wraps = {}
    for spec in geo.values():
        for w in spec["wraps"]:
            wraps.setdefault(w["host"], []).append(w)
    B = c["bodies"]
    g = float(np.linalg.norm(c["gravity"]))
    L = []
    L.append("<!-- h0914: planar 9-DoF, 14-muscle human, generated by scripts/build_h0914.py from SCONE's")
    L.append(f"     Human0914.osim (OpenSim model '{c['name']}', opensim-org/SCONE {SCONE_PATH}, commit")
    L.append(f"     {SCONE_COMMIT[:12]}; SCONE is GPL-3.0, the model's credits ask for CC-BY 3.0 attribution:")
    L.append("     'A planar reduced gait model with 9 degrees of freedom and 18 muscles by Ajay Seth', Delp et al. 1990,")
    L.append("     Anderson & Pandy 1999/2001, Yamaguchi & Zajac 1989; reduced to 14 muscles after Geyer & Herr 2010 and")
    L.append("     adapted by Thomas Geijtenbeek). Derived numbers only; see models/README.md, section h0914.")
    L.append("     Frames: OpenSim (x fwd, y up, z right) -> MuJoCo (x fwd, y left, z up); hinge axis 0 -1 0 keeps")
    L.append("     OpenSim signs. Knee: OpenSim's spline knee (tibia translating with the angle) -> a fixed pivot fitted")
    L.append(f"     over knee {KNEE_FIT_DEG[0]:g}..{KNEE_FIT_DEG[1]:g} deg (tibia origin within {pivot['max_mm']:.1f} mm). Conditional and")
    L.append("     moving path points -> wrapping cylinders / a fixed point fitted to OpenSim's lengths.")
    L.append("     bifemsh_* and rect_fem_* are zero-force placeholders (Human0914 has no such muscles): constant-")
    L.append("     length tendons, force 0; muscle_present = 0. Contact: Hunt-Crossley linearised per sphere. -->")
    if src_note:
        L.append(f"<!-- {src_note} -->")
    L.append('<mujoco model="h0914">')
    L.append('  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>')
    L.append(f'  <option timestep="{TIMESTEP:g}" integrator="Euler" iterations="1" ls_iterations="4" '
             f'cone="pyramidal" gravity="0 0 {-g:.6g}">')
    L.append('    <flag frictionloss="disable"/>')
    L.append("  </option>")
    mu = contact["mu"] if contact else 0.9
    L.append("  <default>")
    L.append('    <geom contype="0" conaffinity="0" group="1" rgba="0.85 0.8 0.7 1"/>')
    L.append('    <site group="3" size="0.005"/>')
    L.append('    <default class="bone"><geom rgba="0.9 0.87 0.8 1"/></default>')
    L.append(f'    <default class="contact"><geom type="sphere" contype="0" conaffinity="1" group="2" condim="3" '
             f'friction="{mu:g} 0.005 0.0001" priority="1" rgba="0.3 0.3 0.9 1"/></default>')
    radius = next(iter(c["spheres"].values()))["radius"]
    L.append(f'    <default class="touch"><site type="sphere" size="{radius + TOUCH_MARGIN:g}" group="4" '
             f'rgba="0 1 0 0.2"/></default>')
    L.append('    <default class="path"><site size="0.004" rgba="0.8 0.2 0.2 1"/></default>')
    L.append('    <tendon width="0.004" rgba="0.8 0.2 0.2 1"/>')
    L.append("  </default>")
    L.append('  <visual><global offwidth="1280" offheight="720"/></visual>')
    L.append("  <asset>")
    L.append('    <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.35 0.4" rgb2="0.4 0.45 0.5" '
             'width="300" height="300"/>')
    L.append('    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>')
    L.append("  </asset>")
    L.append("  <worldbody>")
    L.append('    <light pos="0 -3 4" dir="0 1 -1" directional="true"/>')
    L.append('    <!-- floor priority 0 < spheres 1: each contact takes its sphere\'s solref/solimp (per host body) -->')
    L.append(f'    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0" '
             f'condim="3" friction="{mu:g} 0.005 0.0001" priority="0"/>')
    pz = B["pelvis"]["joint"]["constants"].get("translation3", 0.0)
    L.append(f'    <body name="pelvis" pos="{fmt(mj([0, 0, pz]))}">  '
             f'<!-- OpenSim pelvis origin; ground_pelvis translation3 = {pz:g} m (lateral, no effect) -->')
    L.append(f"      {inertial_xml(c, fr, ['pelvis'])}")
    L.append('      <joint name="pelvis_tx" type="slide" axis="1 0 0" limited="false" armature="0" damping="0"/>')
    L.append('      <joint name="pelvis_tz" type="slide" axis="0 0 1" limited="false" armature="0" damping="0"/>')
    L.append('      <joint name="pelvis_tilt" type="hinge" axis="0 -1 0" limited="false" armature="0" damping="0"/>')
    L.append('      <site name="pelvis_origin" pos="0 0 0" size="0.01"/>')
    L.append(f'      <geom class="bone" type="ellipsoid" size="0.07 0.12 0.06" pos="{fmt(fr.local("pelvis", B["pelvis"]["com"]))}"/>')
    L += ["      " + s for s in sites.get("pelvis", [])]
    for w in wraps.get("pelvis", []):
        L += ["      " + s for s in wrap_xml(w)]
    tj = B["torso"]["joint"]
    head = mj([B["torso"]["com"][0], 0.67, 0])
    L.append(f'      <body name="torso" pos="{fmt(fr.local("pelvis", tj["pos_in_parent"]))}">  '
             f'<!-- {tj["type"]} back: welded -->')
    L.append(f"        {inertial_xml(c, fr, ['torso'])}")
    L.append(f'        <geom class="bone" type="capsule" size="0.1" fromto="0 0 0.05 {fmt(head * [1, 1, 0.8])}"/>')
    L.append(f'        <geom class="bone" type="sphere" size="0.1" pos="{fmt(head)}"/>')
    L.append("      </body>")
    for side in SIDES:
        L += leg_xml(c, fr, pivot, side, sites, wraps, knee, contact, "      ")
    L.append("    </body>")
    L.append("  </worldbody>")
    L.append("  <tendon>")
    for side in SIDES:
        for base in MUSCLES_PER_LEG:
            mname = f"{base}_{side}"
            if base in ABSENT:
                L.append(f'    <spatial name="{mname}"><site site="{mname}_a"/><site site="{mname}_b"/></spatial>'
                         f'  <!-- placeholder: constant length -->')
                continue
            pts = []
            for kind, name in paths[mname]:
                if kind == "site":
                    pts.append(f'<site site="{name}"/>')
                else:
                    pts.append(f'<geom geom="{name}" sidesite="{name}_side"/>')
            L.append(f'    <spatial name="{mname}">{" ".join(pts)}</spatial>')
    L.append("  </tendon>")
    L.append("  <actuator>")
    b = 0.5 * (1.0 + RIGID_LMAX)
    fpmax = 1.0 / (0.5 + (1.7 - b) / (b - 1.0))
    pens, fmaxs, present = [], [], []
    for side in SIDES:
        for base in MUSCLES_PER_LEG:
            mname = f"{base}_{side}"
            if base in ABSENT:
                lopt, lsl, fmax, pen, vmax, force = PLACEHOLDER["lopt"], PLACEHOLDER["lslack"], PLACEHOLDER["fmax"], 0.0, 10.0, 0.0
                ta, td = 0.01, 0.04
                note = "placeholder, no force"
                present.append(0)
            else:
                m = c["muscles"][mname]
                fmax, lopt = m["max_isometric_force"], m["optimal_fiber_length"]
                lsl, pen = m["tendon_slack_length"], m["pennation_angle_at_optimal"]
                vmax = m["max_contraction_velocity"]
                ta, td = m["activation_time_constant"], m["deactivation_time_constant"]
                force = fmax * math.cos(pen)
                note = f"{m['type']}: Fmax {fmax:g} N, lopt {lopt:g}, lslack {lsl:g}, pennation {pen:.6g}"
                present.append(1)
            pens.append(pen)
            fmaxs.append(fmax)
            lr = (lsl + lopt * MUSCLE_RANGE[0], lsl + lopt * MUSCLE_RANGE[1])
            L.append(f'    <muscle name="{mname}" tendon="{mname}" force="{force:.6g}" '
                     f'lengthrange="{lr[0]:.6g} {lr[1]:.6g}" range="{MUSCLE_RANGE[0]:g} {MUSCLE_RANGE[1]:g}" '
                     f'lmin="{RIGID_LMIN:g}" lmax="{RIGID_LMAX:g}" vmax="{vmax:g}" fpmax="{fpmax:.4g}" '
                     f'fvmax="{RIGID_FVMAX:g}" timeconst="{ta:g} {td:g}" tausmooth="0.01"/>  <!-- {note} -->')
    L.append("  </actuator>")
    L.append("  <custom>  <!-- per actuator, in actuator order: pennation [rad], Fmax [N], 1 = muscle of Human0914 -->")
    L.append(f'    <numeric name="muscle_pennation" size="{len(pens)}" data="{fmt(pens, 8)}"/>')
    L.append(f'    <numeric name="muscle_fmax" size="{len(fmaxs)}" data="{fmt(fmaxs, 8)}"/>')
    L.append(f'    <numeric name="muscle_present" size="{len(present)}" data="{fmt(present)}"/>')
    L.append("  </custom>")
    L.append("  <sensor>")
    for side in SIDES:
        for part in ("heel", "toe"):
            L.append(f'    <touch name="{part}_{side}" site="{part}_{side}_touch"/>')
    L.append("  </sensor>")
    if keyframe:
        L.append("  <keyframe>")
        L.append(keyframe)
        L.append("  </keyframe>")
    L.append("</mujoco>")
    return "\n".join(L) + "\n"


def leg_xml(c, fr, pivot, side, sites, wraps, knee, contact, ind) -> list[str]:
    B = c["bodies"]
    L = []
    hip = B[f"femur_{side}"]["joint"]
    rng = {k.rsplit("_", 1)[0]: v for k, v in hip["ranges"].items()}
    ank = B[f"talus_{side}"]["joint"]
    rng.update({k.rsplit("_", 1)[0]: v for k, v in ank["ranges"].items()})
    # femur: frame = OpenSim femur frame (hip centre)
    L.append(f'{ind}<body name="femur_{side}" pos="{fmt(fr.local("pelvis", hip["pos_in_parent"]))}">')
    L.append(f"{ind}  {inertial_xml(c, fr, [f'femur_{side}'])}")
    L.append(f'{ind}  <joint name="hip_{side}" type="hinge" axis="0 -1 0" limited="false" '
             f'range="{rng["hip_flexion"][0]:.6g} {rng["hip_flexion"][1]:.6g}" armature="{ARMATURE["hip"]:g}" '
             f'damping="{JOINT_DAMPING:g}"/>  <!-- OpenSim: unclamped, no limit force -->')
    cf = pivot["c_f"] * np.array([1, 1, 1 if side == "r" else -1])
    L.append(f'{ind}  <geom class="bone" type="capsule" size="0.035" fromto="0 0 0 {fmt(mj(cf))}"/>')
    for base in ABSENT:           # placeholder tendons: two femur sites 0.2 m apart (constant length)
        L.append(f'{ind}  <site name="{base}_{side}_a" pos="0 0 -0.05"/><site name="{base}_{side}_b" pos="0 0 -0.25"/>')
    L += [f"{ind}  {s}" for s in sites.get(f"femur_{side}", [])]
    for w in wraps.get(f"femur_{side}", []):
        L += [f"{ind}  {s}" for s in wrap_xml(w)]
    # tibia: frame at the fitted knee pivot
    lim = c["limits"].get(f"knee_angle_{side}")
    kr = knee["range"] if knee else (math.radians(lim["lower_limit"]), math.radians(lim["upper_limit"]))
    kref = f' solreflimit="{knee["solref"]}" solimplimit="{knee["solimp"]}"' if knee else ""
    L.append(f'{ind}  <body name="tibia_{side}" pos="{fmt(mj(cf))}">  <!-- knee pivot: femur {fmt(cf, 5)}, '
             f'tibia {fmt(pivot["c_t"], 5)} (OpenSim frames) -->')
    L.append(f"{ind}    {inertial_xml(c, fr, [f'tibia_{side}'])}")
    L.append(f'{ind}    <joint name="knee_{side}" type="hinge" axis="0 -1 0" limited="true" '
             f'range="{kr[0]:.9g} {kr[1]:.9g}" armature="{ARMATURE["knee"]:g}" damping="{JOINT_DAMPING:g}"{kref}/>'
             f'  <!-- CoordinateLimitForce KneeLimit_{side} -->')
    ankle_pos = fr.local(f"tibia_{side}", ank["pos_in_parent"])
    L.append(f'{ind}    <geom class="bone" type="capsule" size="0.03" fromto="0 0 0 {fmt(ankle_pos)}"/>')
    L += [f"{ind}    {s}" for s in sites.get(f"tibia_{side}", [])]
    for w in wraps.get(f"tibia_{side}", []):
        L += [f"{ind}    {s}" for s in wrap_xml(w)]
    # foot: MuJoCo calcn = OpenSim talus + calcn (welded subtalar), frame at the ankle
    L.append(f'{ind}    <body name="calcn_{side}" pos="{fmt(ankle_pos)}">  <!-- OpenSim talus_{side} + calcn_{side} -->')
    L.append(f"{ind}      {inertial_xml(c, fr, [f'talus_{side}', f'calcn_{side}'])}")
    L.append(f'{ind}      <joint name="ankle_{side}" type="hinge" axis="0 -1 0" limited="false" '
             f'range="{rng["ankle_angle"][0]:.6g} {rng["ankle_angle"][1]:.6g}" armature="{ARMATURE["ankle"]:g}" '
             f'damping="{JOINT_DAMPING:g}"/>  <!-- OpenSim: unclamped, no limit force -->')
    L += [f"{ind}      {s}" for s in sites.get(f"calcn_{side}", [])]
    mtp = B[f"toes_{side}"]["joint"]["pos_in_parent"]
    toes_pos = fr.local(f"calcn_{side}", mtp)
    sph = {n.split("_", 1)[1]: v for n, v in c["spheres"].items() if n.startswith(f"{side}_")}

    def sphere(part, s, pad):
        host = fr.host[s["body"]]
        p = fr.local(s["body"], s["pos"])             # in its host body's frame
        cref = ""
        if contact:
            cb = contact["bodies"][host]
            cref = f' solref="{cb["solref"]}" solimp="{cb["solimp"]}"'
        return [f'{pad}<geom name="{part}_{side}" class="contact" size="{s["radius"]:g}" pos="{fmt(p)}"{cref}/>',
                f'{pad}<site name="{part}_{side}_touch" class="touch" pos="{fmt(p)}"/>']
    L += sphere("heel", sph["heel"], f"{ind}      ")
    heel_p = fr.local(sph["heel"]["body"], sph["heel"]["pos"])
    L.append(f'{ind}      <geom class="bone" type="capsule" size="0.025" fromto="{fmt(heel_p)} {fmt(toes_pos)}"/>')
    L.append(f'{ind}      <body name="toes_{side}" pos="{fmt(toes_pos)}">  <!-- {B[f"toes_{side}"]["joint"]["type"]} mtp -->')
    L.append(f"{ind}        {inertial_xml(c, fr, [f'toes_{side}'])}")
    L += sphere("toe", sph["toe"], f"{ind}        ")
    L += [f"{ind}        {s}" for s in sites.get(f"toes_{side}", [])]
    L.append(f"{ind}      </body>")
    L.append(f"{ind}    </body>")
    L.append(f"{ind}  </body>")
    L.append(f"{ind}</body>")
    return L


# --- fitting the conditional / moving points -------------------------------------------------
FIT_COORD = {"iliopsoas": ("hip", "hip_flexion", np.arange(-30.0, 90.1, 2.5)),
             "gastroc": ("knee", "knee_angle", -np.arange(0.0, 120.1, 2.5)),
             "vasti": ("knee", "knee_angle", -np.arange(0.0, 120.1, 2.5))}


def opensim_curve(osim_path: Path, mname: str, coord: str, degs) -> tuple[np.ndarray, np.ndarray]:
    """OpenSim length and moment arm of ``mname`` along one coordinate (others 0)."""
    m, s, cs = _model_at_zero(osim_path)
    q = cs.get(coord)
    mu = m.getMuscles().get(mname)
    L, A = [], []
    for d in degs:
        q.setValue(s, math.radians(float(d)), False)
        m.realizePosition(s)
        L.append(mu.getLength(s))
        A.append(mu.computeMomentArm(s, q))
    return np.array(L), np.array(A)


def mujoco_curve(model, tendon: str, joint: str, degs, base: dict | None = None, h: float = 1e-6):
    """MuJoCo tendon length and moment arm -dL/dq (central differences) along one joint."""
    import mujoco
    d = mujoco.MjData(model)
    t = model.tendon(tendon).id
    a = model.jnt_qposadr[model.joint(joint).id]

    def length(q):
        d.qpos[:] = 0.0
        for j, v in (base or {}).items():
            d.qpos[model.jnt_qposadr[model.joint(j).id]] = v
        d.qpos[a] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        mujoco.mj_tendon(model, d)
        return float(d.ten_length[t])
    qs = np.radians(np.asarray(degs, float))
    L = np.array([length(q) for q in qs])
    A = np.array([-(length(q + h) - length(q - h)) / (2 * h) for q in qs])
    return L, A


FIT_PARAMS = {"iliopsoas": ("x", "y", "radius"), "gastroc": ("x", "y", "radius"),
              "vasti": ("p3x", "p3y", "p4x", "p4y")}


def fit_geometry(osim_path: Path, c: dict, fr: Frames, pivot: dict) -> tuple[dict, dict]:
    """Least-squares fit (scipy) of the wrap cylinders (and vasti's fixed tibial point) to
    OpenSim's musculotendon length and moment arm along the muscle's FIT_COORD (right leg;
    the left is its mirror). Residual = [L_mjc - L_osim, arm_mjc - arm_osim] [m]."""
    import mujoco
    from scipy.optimize import least_squares
    fit = {"iliopsoas": dict(PSOAS_WRAP0), "gastroc": dict(GASTROC_WRAP0)}
    p3 = next(p for p in c["muscles"]["vasti_r"]["path"] if p["kind"] == "ConditionalPathPoint")
    p4 = next(p for p in c["muscles"]["vasti_r"]["path"] if p["kind"] == "MovingPathPoint")
    fit["vasti"] = dict(p3x=p3["pos"][0], p3y=p3["pos"][1],          # start: OpenSim's P3 and
                        p4x=p4["pos"][0], p4y=p4["pos"][1], p4z=p4["pos"][2])   # P4's default location
    report = {}
    for base, keys in FIT_PARAMS.items():
        joint, coord, degs = FIT_COORD[base]
        L0, A0 = opensim_curve(osim_path, f"{base}_r", f"{coord}_r", degs)

        def resid(x):
            f = dict(fit)
            f[base] = dict(fit[base], **dict(zip(keys, x)))
            m = mujoco.MjModel.from_xml_string(build_xml(c, fr, pivot, f, None, None))
            L, A = mujoco_curve(m, f"{base}_r", f"{joint}_r", degs)
            return np.concatenate([L - L0, A - A0])
        x0 = np.array([fit[base][k] for k in keys])
        lo = np.array([x0[i] - 0.05 if k != "radius" else 0.004 for i, k in enumerate(keys)])
        hi = np.array([x0[i] + 0.05 if k != "radius" else 0.06 for i, k in enumerate(keys)])
        r0 = resid(x0)
        sol = least_squares(resid, x0, bounds=(lo, hi), diff_step=1e-3, x_scale=0.01)
        fit[base].update(dict(zip(keys, sol.x)))
        n = len(degs)
        report[base] = {"start_rms_length_cm": float(np.sqrt(np.mean(r0[:n] ** 2))) * 100,
                        "start_rms_arm_cm": float(np.sqrt(np.mean(r0[n:] ** 2))) * 100,
                        "rms_length_cm": float(np.sqrt(np.mean(sol.fun[:n] ** 2))) * 100,
                        "rms_arm_cm": float(np.sqrt(np.mean(sol.fun[n:] ** 2))) * 100,
                        "params": {k: float(v) for k, v in zip(keys, sol.x)}}
    return fit, report


# --- stand pose -------------------------------------------------------------------------------
def standing_pose(model, depth: float) -> tuple[np.ndarray, float]:
    """qpos of the 'stand' keyframe (gait2d_walk's construction): STAND joint angles, the body
    above the ankles rotated forward by delta (ankle + delta, pelvis tilt - delta; feet flat)
    until the whole-body COM is over the centroid of the four spheres, pelvis height so that
    the mean sphere penetration is ``depth`` [m] (the linear springs' static sag). The COM
    of Human0914 is 4.7 cm behind the sphere centroid at delta = 0, which the soft springs
    cannot hold (the body tips back)."""
    import mujoco
    d = mujoco.MjData(model)
    adr = {model.joint(i).name: model.jnt_qposadr[i] for i in range(model.njnt)}
    gid = [model.geom(f"{p}_{s}").id for s in SIDES for p in ("heel", "toe")]
    pel, foot = model.body("pelvis").id, model.body("calcn_r").id
    delta = 0.0
    for _ in range(10):                      # fixed point: COM shift ~ COM height * delta
        q = np.zeros(model.nq)
        for side in SIDES:
            for jn, v in STAND.items():
                q[adr[f"{jn}_{side}"]] = v + (delta if jn == "ankle" else 0.0)
        q[adr["pelvis_tilt"]] = -(sum(STAND.values()) + delta)
        d.qpos[:] = q
        mujoco.mj_forward(model, d)
        err = np.mean([d.geom_xpos[i][0] for i in gid]) - d.subtree_com[pel][0]
        delta += err / (d.subtree_com[pel][2] - d.xpos[foot][2])
    bottoms = [d.geom_xpos[i][2] - model.geom_size[i][0] for i in gid]
    q[adr["pelvis_tz"]] = -float(np.mean(bottoms)) - depth
    return q, delta


# --- reference JSON ---------------------------------------------------------------------------
def _round(x, nd=6):
    return np.round(np.asarray(x, float), nd).tolist()


def write_reference(ref: dict, c: dict, pivot: dict, path: Path, osim_path: Path) -> None:
    tables = {}
    for key in ("tables", "tables_left"):
        tables[key] = {m: {"coords": t["coords"], "grid_deg": t["grid_deg"], "length": _round(t["length"]),
                           "moment_arm": _round(t["moment_arm"]),
                           "max_abs_arm_unspanned": float(t["max_abs_arm_unspanned"])}
                       for m, t in ref[key].items()}
    out = {
        "source": ("Derived with opensim " + ref["opensim_version"] + " by scripts/build_h0914.py from SCONE's "
                   "Human0914.osim (OpenSim model 'f0914m'), opensim-org/SCONE " + SCONE_PATH + " at commit "
                   + SCONE_COMMIT + " (same file as scenarios/Tutorials/data/Human0914.osim at 6c8e8e3e). "
                   "SCONE is GPL-3.0; the model's credits (gait10dof18musc lineage: Delp et al. 1990, "
                   "Anderson & Pandy 1999/2001, Yamaguchi & Zajac 1989; A. Seth; adapted by T. Geijtenbeek) "
                   "ask for CC-BY 3.0 attribution. Numbers only; the file is not copied."),
        "osim_sha256": _sha256(osim_path),
        "convention": ("moment_arm = OpenSim Muscle.computeMomentArm = -dL/dq [m] about each of 'coords' "
                       "(OpenSim coordinate names without side; knee_angle < 0 in flexion), on the grid "
                       "'grid_deg' (the other coordinates and the pelvis at 0); length = musculotendon path "
                       "length [m]. mass_matrix: joint-space M [kg, kg m, kg m^2] in 'coordinates' order, from "
                       "kinetic energies (calcKineticEnergy) with unit speeds, pelvis_ty = 1 m."),
        "opensim_version": ref["opensim_version"],
        "total_mass": ref["total_mass"], "bodies": ref["bodies"], "coordinates": ref["coordinates"],
        "coordinate_ranges": ref["coordinate_ranges"],
        "mass_matrix": {k: {"deg": v["deg"], "M": _round(v["M"], 9)} for k, v in ref["mass_matrix"].items()},
        "knee_limit_torque": ref["knee_limit_torque"], "hunt_crossley": ref["hunt_crossley"],
        "muscles": ref["muscles"], "knee_pivot_fit": {k: (_round(v) if isinstance(v, np.ndarray) else v)
                                                      for k, v in pivot.items()},
        **tables,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")


def _sha256(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def default_osim() -> str | None:
    d = os.environ.get("MJXGAIT_SCONE_CASE")
    return str(Path(d) / "Human0914.osim") if d else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--osim", default=default_osim(),
                    help="SCONE's Human0914.osim (default $MJXGAIT_SCONE_CASE/Human0914.osim)")
    ap.add_argument("--out", default=str(REPO / "models" / "h0914.xml"))
    ap.add_argument("--reference", default=str(REPO / "tests" / "data" / "h0914_opensim.json"))
    ap.add_argument("--no-reference", action="store_true", help="do not (re)write the opensim reference JSON")
    a = ap.parse_args(argv)
    if not a.osim or not Path(a.osim).is_file():
        print(f"error: Human0914.osim not found ({a.osim!r}); pass --osim or set MJXGAIT_SCONE_CASE "
              "(docs/scone.md says how to get it)", file=sys.stderr)
        return 2
    import mujoco
    t0 = time.time()
    osim_path = Path(a.osim)
    c = parse_osim(osim_path)
    pivot = knee_pivot(osim_path, "r")
    pl = knee_pivot(osim_path, "l")
    if not np.allclose(pl["c_t"][:2], pivot["c_t"][:2], atol=1e-9):
        raise ValueError("left and right knees differ; not handled")
    fr = Frames(c, pivot)
    fit, fit_report = fit_geometry(osim_path, c, fr, pivot)
    # pass 1: invweights for the contact and knee-limit solrefs
    m1 = mujoco.MjModel.from_xml_string(build_xml(c, fr, pivot, fit, None, None))
    mass = float(np.sum(m1.body_mass))
    bw = mass * float(np.linalg.norm(c["gravity"]))
    inv = {b: float(m1.body_invweight0[m1.body(b).id, 0]) for s in SIDES for b in (f"calcn_{s}", f"toes_{s}")}
    contact = contact_params(c, inv, bw)
    knee = limit_params(c["limits"]["knee_angle_r"], float(m1.dof_invweight0[m1.jnt_dofadr[m1.joint("knee_r").id]]))
    m2 = mujoco.MjModel.from_xml_string(build_xml(c, fr, pivot, fit, contact, knee))
    stand_depth = bw / 4.0 / contact["K"]
    q, delta = standing_pose(m2, stand_depth)
    xml = build_xml(c, fr, pivot, fit, contact, knee, f'    <key name="stand" qpos="{fmt(q, 7)}"/>')
    m3 = mujoco.MjModel.from_xml_string(xml)
    Path(a.out).write_text(xml)
    print(f"wrote {a.out}: nq={m3.nq} nu={m3.nu} ntendon={m3.ntendon} mass={float(np.sum(m3.body_mass)):.4f} kg "
          f"(opensim file {sum(b['mass'] for b in c['bodies'].values()):.4f} kg)")
    print(f"knee pivot: femur {fmt(pivot['c_f'], 5)}, tibia {fmt(pivot['c_t'], 5)} (OpenSim frames); "
          f"tibia origin rms {pivot['rms_mm']:.2f} mm, max {pivot['max_mm']:.2f} mm over {KNEE_FIT_DEG} deg")
    for k, v in fit_report.items():
        print(f"fit {k}: length rms {v['start_rms_length_cm']:.3f} -> {v['rms_length_cm']:.3f} cm, arm rms "
              f"{v['start_rms_arm_cm']:.3f} -> {v['rms_arm_cm']:.3f} cm; " +
              ", ".join(f"{p}={x:.5f}" for p, x in v["params"].items()))
    print(f"contact: HC a = {contact['a']:.6g} N/m^1.5; per-sphere load {contact['load']:.1f} N at depth "
          f"{contact['depth'] * 1e3:.2f} mm -> K {contact['K']:.6g} N/m, B {contact['B']:.6g} N s/m, mu {contact['mu']:g}")
    for b, v in contact["bodies"].items():
        print(f"  {b}: invweight0 {v['invweight']:.5g}, d {v['d']:.4f}, virtual mass {v['m_virtual']:.3f} kg, "
              f"solref {v['solref']!r}")
    print(f"knee limit: K {knee['K']:.6g} N m/rad, B {knee['B']:.6g} N m s/rad, d {knee['d']:.4f}, "
          f"virtual inertia {knee['I_virtual']:.4f} kg m^2, solref {knee['solref']!r}")
    print(f"stand: ankle +{delta:.4f} rad (COM over the sphere centroid), mean sphere depth {stand_depth * 1e3:.2f} mm, "
          f"qpos {fmt(q, 7)}")
    if not a.no_reference:
        ref = opensim_reference(osim_path, c)
        write_reference(ref, c, pivot, Path(a.reference), osim_path)
        print(f"wrote {a.reference} ({Path(a.reference).stat().st_size / 1024:.0f} KiB)")
    print(f"done in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
