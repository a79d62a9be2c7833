"""OpenSim files of a run: ``python -m mjxgait.export RUN_DIR [--model NAME|PATH]``.

From ``RUN_DIR/trajectory.npz`` (written by :func:`mjxgait.output.report.write_outputs`), with
the model the run's ``summary.json`` records (:func:`run_model`), it writes next to it (or into
``--out``):

- ``kinematics.mot``: the 10 coordinates of OpenSim's gait10dof18musc (pelvis_tilt,
  pelvis_tx, pelvis_ty, hip_flexion_r, knee_angle_r, ankle_angle_r, the same ``_l``,
  lumbar_extension), rotations in degrees (``inDegrees=yes``), translations in m. They are
  the MuJoCo ``qpos`` of gait2d (SCONE H0918, built from gait10dof18musc's geometry): every
  hinge turns about MuJoCo -y = OpenSim +z (x forward, y up, z right), so the values carry
  OpenSim's signs (hip flexion > 0, knee flexion < 0, ankle dorsiflexion > 0, pelvis_tilt
  = -trunk lean); pelvis_ty = MuJoCo pelvis_tz (pelvis origin height). H0918 welds the torso
  to the pelvis: lumbar_extension is 0.
- ``grf.mot``: ground reaction forces in OpenSim's external-loads layout (as
  ``subject01_walk_grf.mot`` of opensim-models): right foot ``ground_force_v{x,y,z}`` [N],
  ``ground_force_p{x,y,z}`` [m] (centre of pressure on the ground, ground frame),
  ``ground_torque_{x,y,z}`` [N m]; left foot the same with the prefix ``1_``. gait2d's
  touch sensors give the normal force only, so ``vx = vz = 0`` and the free torque is 0;
  ``vy`` = (heel + toe) x body weight and the centre of pressure is the force-weighted mean
  of the heel and toe contact spheres (the midpoint of the two when unloaded).
- ``grf.xml``: the matching ExternalLoads (right -> calcn_r, left -> calcn_l, expressed in
  ground, data file grf.mot).
- ``excitations.sto`` (columns = muscle names, OpenSim's controls layout) and
  ``activations.sto`` (columns ``/forceset/<muscle>/activation``, OpenSim 4 state names);
  the 18 muscles have gait10dof18musc's names.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxgait.core.types import MUSCLE_NAMES

G = 9.81            # as mjxgait.body.model.G (body weight = total mass * G)

# OpenSim coordinate <- gait2d (MuJoCo) joint; None = not in gait2d (written as 0)
COORDINATES: tuple[tuple[str, str | None, bool], ...] = (   # (opensim name, mujoco joint, rotational)
    ("pelvis_tilt", "pelvis_tilt", True), ("pelvis_tx", "pelvis_tx", False),
    ("pelvis_ty", "pelvis_tz", False),
    ("hip_flexion_r", "hip_r", True), ("knee_angle_r", "knee_r", True), ("ankle_angle_r", "ankle_r", True),
    ("hip_flexion_l", "hip_l", True), ("knee_angle_l", "knee_l", True), ("ankle_angle_l", "ankle_l", True),
    ("lumbar_extension", None, True),
)
GRF_FOOT_PREFIX = {"r": "", "l": "1_"}          # as OpenSim's example GRF files
GRF_BODY = {"r": "calcn_r", "l": "calcn_l"}


def write_storage(path, names, t, data, *, in_degrees: bool, title: str | None = None) -> Path:
    """An OpenSim Storage / TimeSeriesTable text file (.mot or .sto): header
    (name, version=1, nRows, nColumns, inDegrees, endheader), then ``time`` and ``names``
    columns, tab-separated, 12 significant digits."""
    path = Path(path)
    data = np.asarray(data, np.float64).reshape(len(t), len(names))
    head = [title or path.name, "version=1", f"nRows={len(t)}", f"nColumns={len(names) + 1}",
            f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time", *names])]
    rows = np.column_stack([np.asarray(t, np.float64), data])
    with open(path, "w") as fh:
        fh.write("\n".join(head) + "\n")
        np.savetxt(fh, rows, fmt="%.12g", delimiter="\t")
    return path


def _mj_model(model):
    import mujoco

    from mjxgait.core.resources import model_path
    return mujoco, mujoco.MjModel.from_xml_path(str(model_path(model)))


#: The model assumed for a run whose summary.json records none (runs written before
#: summary.json had ``model``): the one export always used then.
OLD_RUN_MODEL = "gait2d"


def _same_model(a: str, b: str) -> bool:
    """True if the model names / paths ``a`` and ``b`` are the same XML file."""
    from mjxgait.core.resources import model_path
    try:
        return model_path(a).resolve() == model_path(b).resolve()
    except FileNotFoundError:
        return str(a) == str(b)


def run_model(run_dir, model: str | None = None) -> str:
    """The model to export ``run_dir`` with (a name of ``models/`` or an XML path): the one
    its ``summary.json`` records (``"model"``, written by
    :func:`mjxgait.output.report.write_outputs`) unless ``model`` is given. A given
    ``model`` that is not the recorded file is used as asked, with a
    :class:`~mjxgait.core.errors.ConfigWarning` (its joints or contact points may differ, so
    the centre of pressure in grf.mot would not be the run's). A run that records no model
    (written before runs recorded it, or a folder without summary.json) is exported with
    ``model``, else :data:`OLD_RUN_MODEL` with a warning that says so."""
    import json
    import warnings

    from mjxgait.core.errors import ConfigError, ConfigWarning
    f = Path(run_dir) / "summary.json"
    try:
        recorded = json.loads(f.read_text()).get("model") if f.is_file() else None
    except (OSError, UnicodeDecodeError, ValueError, AttributeError) as e:
        raise ConfigError(f"{f} is not readable JSON ({e})") from None
    if recorded is None:
        if model is not None:
            return model
        hint = _config_model_hint(f)
        warnings.warn(f"{f if f.is_file() else Path(run_dir)} records no model (a run written before runs "
                      f"recorded it): assuming {OLD_RUN_MODEL}, as earlier versions did{hint}",
                      ConfigWarning, stacklevel=2)
        return OLD_RUN_MODEL
    if model is not None and not _same_model(model, recorded):
        warnings.warn(f"model {model} is not the model this run used ({recorded}, recorded in {f}); exporting "
                      f"with {model} as asked, so the centre of pressure in grf.mot is not the run's "
                      f"(without --model it uses {recorded})", ConfigWarning, stacklevel=2)
        return model
    return recorded if model is None else model


def _config_model_hint(summary: Path) -> str:
    """For an old run's warning: the model its config (``summary.json["config"]``, a config
    of ``sweeps/``) uses now, if that is not :data:`OLD_RUN_MODEL`; else a plain hint."""
    import json
    import warnings
    try:
        name = json.loads(summary.read_text()).get("config")
        from mjxgait.scenario.config import load_config
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            now = load_config(name).model if isinstance(name, str) and name else None
    except Exception:                    # no summary, an unknown or unloadable config: no config to name
        now = None
    if now is None or _same_model(now, OLD_RUN_MODEL):
        return "; pass --model if the run used another"
    return f"; its config {name} now runs {now}: pass --model {now} if the run used it"


def coordinates(qpos: np.ndarray, mj_model) -> tuple[list[str], np.ndarray]:
    """(names, values (T, 10)) in OpenSim units: degrees for rotations, m for translations."""
    import mujoco
    cols = []
    for name, joint, rot in COORDINATES:
        if joint is None:
            v = np.zeros(len(qpos))
        else:
            j = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, joint)
            if j < 0:
                from mjxgait.core.errors import ConfigError
                raise ConfigError(f"model has no joint {joint!r} (for OpenSim {name})")
            v = np.asarray(qpos, np.float64)[:, mj_model.jnt_qposadr[j]]
        cols.append(np.degrees(v) if rot else v)
    return [c[0] for c in COORDINATES], np.column_stack(cols)


def ground_forces(qpos, grf_heel, grf_toe, mj_model) -> tuple[list[str], np.ndarray]:
    """(names, values (T, 18)) of the external-loads layout (module docstring)."""
    import mujoco
    data = mujoco.MjData(mj_model)
    sid = {f"{p}_{s}": mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, f"{p}_{s}_touch")
           for p in ("heel", "toe") for s in ("r", "l")}
    T = len(qpos)
    pos = {k: np.zeros((T, 3)) for k in sid}
    for i in range(T):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(mj_model, data)
        for k, s in sid.items():
            pos[k][i] = data.site_xpos[s]
    bw = float(np.sum(mj_model.body_mass) * G)
    cols = {}
    for leg, s in (("r", 0), ("l", 1)):
        fh, ft = np.asarray(grf_heel)[:, s] * bw, np.asarray(grf_toe)[:, s] * bw     # [N]
        f = fh + ft
        w = np.where(f > 1e-9, fh / np.where(f > 1e-9, f, 1.0), 0.5)                  # heel share
        cop = w[:, None] * pos[f"heel_{leg}"] + (1 - w[:, None]) * pos[f"toe_{leg}"]   # MuJoCo frame
        pre = GRF_FOOT_PREFIX[leg]
        cols.update({f"{pre}ground_force_vx": np.zeros(T), f"{pre}ground_force_vy": f,
                     f"{pre}ground_force_vz": np.zeros(T),
                     f"{pre}ground_force_px": cop[:, 0], f"{pre}ground_force_py": np.zeros(T),
                     f"{pre}ground_force_pz": -cop[:, 1]})                           # OpenSim z = -MuJoCo y
    for leg in ("r", "l"):
        pre = GRF_FOOT_PREFIX[leg]
        cols.update({f"{pre}ground_torque_{a}": np.zeros(T) for a in "xyz"})
    names = list(cols)
    return names, np.column_stack([cols[n] for n in names])


def external_loads_xml(datafile: str) -> str:
    """OpenSim ExternalLoads document for :func:`ground_forces` columns in ``datafile``."""
    forces = []
    for leg, name in (("r", "right"), ("l", "left")):
        pre = GRF_FOOT_PREFIX[leg]
        forces.append(f"""			<ExternalForce name="{name}">
				<applied_to_body>{GRF_BODY[leg]}</applied_to_body>
				<force_expressed_in_body>ground</force_expressed_in_body>
				<point_expressed_in_body>ground</point_expressed_in_body>
				<force_identifier>{pre}ground_force_v</force_identifier>
				<point_identifier>{pre}ground_force_p</point_identifier>
				<torque_identifier>{pre}ground_torque_</torque_identifier>
			</ExternalForce>""")
    return ("<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\n"
            "\t<ExternalLoads name=\"mjxgait_grf\">\n\t\t<objects>\n" + "\n".join(forces) +
            f"\n\t\t</objects>\n\t\t<groups />\n\t\t<datafile>{datafile}</datafile>\n"
            "\t</ExternalLoads>\n</OpenSimDocument>\n")


def export_run(run_dir, out_dir=None, *, model: str | None = None) -> list[Path]:
    """Write the OpenSim files of ``run_dir/trajectory.npz`` (module docstring) into
    ``out_dir`` (default ``run_dir``) with the run's own model, or ``model`` (a name of
    ``models/`` or an XML path; :func:`run_model` says which is used and warns when it is
    not the run's). Returns the paths written."""
    run_dir = Path(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir
    f = run_dir / "trajectory.npz"
    if not f.is_file():
        raise FileNotFoundError(f"{f} not found (a simulate run folder, or a sweep's best/)")
    model = run_model(run_dir, model)
    _, m = _mj_model(model)
    need = ("t", "qpos", "grf_heel", "grf_toe", "excitation", "activation", "muscle_names")
    try:
        with np.load(f) as z:
            tr = {k: z[k] for k in need}
    except Exception as e:          # truncated / not an npz / an older run without qpos
        from mjxgait.core.errors import ConfigError
        raise ConfigError(f"{f} is not a readable mjxgait trajectory with {', '.join(need)} "
                          f"({type(e).__name__}: {e})") from None
    if tr["qpos"].shape[-1] != m.nq:
        from mjxgait.core.errors import ConfigError
        raise ConfigError(f"{f}: qpos has {tr['qpos'].shape[-1]} entries, model {model} has nq = {m.nq}")
    out.mkdir(parents=True, exist_ok=True)
    t = tr["t"]
    muscles = [str(x) for x in tr["muscle_names"]] or list(MUSCLE_NAMES)
    names, q = coordinates(tr["qpos"], m)
    gnames, g = ground_forces(tr["qpos"], tr["grf_heel"], tr["grf_toe"], m)
    paths = [write_storage(out / "kinematics.mot", names, t, q, in_degrees=True, title="mjxgait_kinematics"),
             write_storage(out / "grf.mot", gnames, t, g, in_degrees=False, title="mjxgait_grf"),
             write_storage(out / "excitations.sto", muscles, t, tr["excitation"], in_degrees=False,
                           title="mjxgait_excitations"),
             write_storage(out / "activations.sto", [f"/forceset/{n}/activation" for n in muscles], t,
                           tr["activation"], in_degrees=False, title="mjxgait_activations")]
    (out / "grf.xml").write_text(external_loads_xml("grf.mot"))
    return paths + [out / "grf.xml"]
