"""OpenSim export (mjxgait.export): the files load in the real ``opensim`` package, the
motion applies to gait10dof18musc (tests/data/opensim, CC BY 3.0) and round-trips, and the
signs are OpenSim's (the bodies land where MuJoCo puts them)."""
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjxgait.output import export
from mjxgait.core.resources import models_dir
from mjxgait.core.types import MUSCLE_NAMES

osim = pytest.importorskip("opensim", reason="the opensim package is not installed (pip install '.[test]')")
OSIM = Path(__file__).parent / "data" / "opensim" / "gait10dof18musc.osim"
osim.Logger.setLevelString("error")        # no mesh-file warnings
osim.Logger.removeFileSink()               # no opensim.log in the working folder


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A synthetic gait2d run folder: joint sinusoids inside the joint ranges, loads on the
    feet, muscle signals in [0, 1] (no simulation needed to test the file formats)."""
    m = mujoco.MjModel.from_xml_path(str(models_dir() / "gait2d.xml"))
    T, dt = 60, 0.01
    t = dt * np.arange(1, T + 1)
    qpos = np.tile(m.qpos0, (T, 1)).astype(np.float64)
    adr = lambda j: m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]  # noqa: E731
    w = 2 * np.pi * t
    qpos[:, adr("pelvis_tx")] = 1.2 * t
    qpos[:, adr("pelvis_tz")] = 0.93 + 0.02 * np.sin(2 * w)
    qpos[:, adr("pelvis_tilt")] = -0.1 + 0.05 * np.sin(w)
    for s, ph in (("r", 0.0), ("l", np.pi)):
        qpos[:, adr(f"hip_{s}")] = 0.3 + 0.4 * np.sin(w + ph)
        qpos[:, adr(f"knee_{s}")] = -0.6 + 0.5 * np.sin(w + ph)
        qpos[:, adr(f"ankle_{s}")] = 0.2 * np.sin(w + ph)
    rng = np.random.default_rng(0)
    heel = np.clip(np.stack([np.sin(w), -np.sin(w)], 1), 0, None)
    toe = np.clip(np.stack([np.cos(w), -np.cos(w)], 1), 0, None) * 0.5
    d = tmp_path_factory.mktemp("run")
    np.savez(d / "trajectory.npz", t=t, qpos=qpos, grf_heel=heel, grf_toe=toe,
             excitation=rng.uniform(0, 1, (T, 18)), activation=rng.uniform(0, 1, (T, 18)),
             muscle_names=np.array(MUSCLE_NAMES))
    files = export.export_run(d, model="gait2d")       # a synthetic run records no model
    return d, m, qpos, files


def test_files_and_headers(run):
    d, _, _, files = run
    assert {p.name for p in files} == {"kinematics.mot", "grf.mot", "grf.xml", "excitations.sto", "activations.sto"}
    head = (d / "kinematics.mot").read_text().splitlines()[:7]
    assert "inDegrees=yes" in head and head[-1].split("\t")[:4] == ["time", "pelvis_tilt", "pelvis_tx", "pelvis_ty"]


def test_motion_applies_to_gait10dof18musc_and_round_trips(run):
    d, m, qpos, _ = run
    model = osim.Model(str(OSIM))
    state = model.initSystem()
    sto = osim.Storage(str(d / "kinematics.mot"))
    assert sto.isInDegrees()
    model.getSimbodyEngine().convertDegreesToRadians(sto)
    arr = sto.getColumnLabels()
    labels = [arr.get(i) for i in range(arr.getSize())][1:]
    coords = model.getCoordinateSet()
    assert labels == [c[0] for c in export.COORDINATES] and all(coords.contains(n) for n in labels)
    assert sto.getSize() == len(qpos)
    mj = mujoco.MjData(m)
    worst, gap = 0.0, 0.0
    for i in range(sto.getSize()):
        row = sto.getStateVector(i).getData()
        for k, name in enumerate(labels):
            coords.get(name).setValue(state, row.get(k), False)
        model.realizePosition(state)
        for name, joint, _ in export.COORDINATES:
            want = 0.0 if joint is None else qpos[i, m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]]
            worst = max(worst, abs(coords.get(name).getValue(state) - want))
        # same signs and frames: the shank and foot land where MuJoCo puts them (the models
        # differ by the knee's small translation), far closer than any sign error would allow
        mj.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, mj)
        for os_body, mj_body in (("tibia_r", "tibia_r"), ("talus_l", "calcn_l"), ("talus_r", "calcn_r")):
            p = model.getBodySet().get(os_body).getPositionInGround(state)
            mj_p = mj.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mj_body)]
            os_in_mj = np.array([p.get(0), -p.get(2), p.get(1)])     # OpenSim (x fwd, y up, z right)
            gap = max(gap, float(np.linalg.norm(os_in_mj - mj_p)))
    assert worst < 1e-6
    assert gap < 0.03, gap


def test_grf_and_muscle_files_are_read(run):
    d, m, _, _ = run
    t = osim.TimeSeriesTable(str(d / "grf.mot"))
    labels = list(t.getColumnLabels())
    for pre in ("", "1_"):
        for k in ("ground_force_vx", "ground_force_vy", "ground_force_vz", "ground_force_px",
                  "ground_force_py", "ground_force_pz", "ground_torque_x", "ground_torque_y", "ground_torque_z"):
            assert pre + k in labels
    z = np.load(d / "trajectory.npz")
    bw = float(np.sum(m.body_mass) * export.G)
    vy = t.getDependentColumn("ground_force_vy").to_numpy()
    np.testing.assert_allclose(vy, (z["grf_heel"][:, 0] + z["grf_toe"][:, 0]) * bw, rtol=1e-9)
    # centre of pressure between the left heel and toe spheres; OpenSim z points right
    mj = mujoco.MjData(m)
    site = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n)  # noqa: E731
    px = t.getDependentColumn("1_ground_force_px").to_numpy()
    for i, q in enumerate(z["qpos"]):
        mj.qpos[:] = q
        mujoco.mj_kinematics(m, mj)
        xs = mj.site_xpos[[site("heel_l_touch"), site("toe_l_touch")], 0]
        assert xs.min() - 1e-9 <= px[i] <= xs.max() + 1e-9
    assert np.all(t.getDependentColumn("1_ground_force_pz").to_numpy() < -0.05)
    assert np.all(t.getDependentColumn("ground_force_pz").to_numpy() > 0.05)
    loads = osim.ExternalLoads(str(d / "grf.xml"), True)
    assert loads.getSize() == 2 and loads.get(0).get_applied_to_body() == "calcn_r"
    assert loads.getDataFileName() == "grf.mot"
    ex = osim.TimeSeriesTable(str(d / "excitations.sto"))
    assert list(ex.getColumnLabels()) == list(MUSCLE_NAMES)
    np.testing.assert_allclose(ex.getDependentColumn("soleus_r").to_numpy(),
                               z["excitation"][:, MUSCLE_NAMES.index("soleus_r")], rtol=1e-10)
    act = osim.TimeSeriesTable(str(d / "activations.sto"))
    assert "/forceset/vasti_l/activation" in list(act.getColumnLabels())
