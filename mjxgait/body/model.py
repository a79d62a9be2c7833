"""The MJX musculoskeletal model (thesis ch. 3): loading, sensor readout and muscle power
(the supportive harness: :mod:`mjxgait.body.harness`; fibre state: :mod:`mjxgait.body.fibers`).

``load_model("gait2d")`` reads ``models/gait2d.xml`` (built by ``scripts/build_gait2d.py``
from SCONE H0918) into a :class:`GaitModel`, which holds the MuJoCo C model, its MJX copy
and the index arrays every other module uses. :func:`sensors` and :func:`muscle_power` are
pure JAX functions of one ``mjx.Data`` (vmap for a batch).

Timing note: after ``mjx.step`` the derived fields of ``data`` (actuator length/velocity/
force, touch sensors, body poses) belong to the state *before* the step's integration,
while ``qpos``/``qvel`` are the new state (MuJoCo semantics); readouts lag one physics step.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mjxgait.core._mjx import local_device, mjx

from mjxgait.body import muscle as msl
from mjxgait.core.resources import model_path, models_dir
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES, Sensors

MODELS_DIR = models_dir()       # the package's copy in a wheel, else the repository's models/
G = 9.81

_forward = jax.jit(mjx.forward)


def _resolve(name_or_path: str | Path) -> Path:
    """The model's XML file (:func:`mjxgait.core.resources.model_path`)."""
    return model_path(name_or_path)


@dataclass(frozen=True, eq=False)       # eq=False: hashable by identity (closed over by jit)
class GaitModel:
    """A loaded model and its index arrays (all numpy, static under jit).

    Attributes:
      name, path:          model name and XML file.
      mj_model:            mujoco.MjModel (C).
      mjx_model:           mjx.Model (``impl="jax"``, differentiable).
      timestep:            physics step [s].
      muscle_actuator_ids: (18,) actuator ids in MUSCLE_NAMES order (index ``data.ctrl``).
      muscle_act_adr:      (18,) addresses in ``data.act`` (activation) of those actuators.
      joint_qpos, joint_qvel: (6,) qpos / qvel addresses of JOINT_NAMES.
      pelvis_qpos, pelvis_qvel: (3,) addresses of pelvis x (forward), z (up), tilt.
      heel_touch_adr, toe_touch_adr: (2,) ``sensordata`` addresses [right, left] [N].
      lopt, lslack:        (18,) optimal fibre / tendon slack length [m] (from lengthrange).
      fmax:                (18,) H0918 max isometric force [N] (the actuator peak force is
                           fmax * cos(pennation): pennation folded into the force).
      pennation:           (18,) pennation angle at lopt [rad] (H0918).
      body_weight:         total mass * 9.81 [N].
      stand_qpos:          (nq,) keyframe "stand".
      pelvis_body:         pelvis body id; pelvis_ipos: (3,) pelvis COM in its frame [m].
      foot_geoms:          (4,) contact sphere geom ids heel_r, toe_r, heel_l, toe_l.
      vmax:                (18,) max shortening velocity [lopt/s] (MuJoCo muscle ``vmax``).
      muscle_model:        the :mod:`mjxgait.body.muscle` model of the ``compliant`` muscles.
      compliant:           (k,) indices (MUSCLE_NAMES order) of the muscles whose force comes
                           from ``muscle_model`` (k = 0: all are MuJoCo's rigid muscles).
      compliant_force_ids: (k,) force actuators on their tendons (ctrl = -tension [N]).
      compliant_tendon_ids: (k,) their tendon ids (length, Jacobian).
      muscle_force_ids:    (18,) the actuator whose ``actuator_force`` is each muscle's
                           (negative) tension: the muscle itself, or its force actuator.
      muscle_params:       :class:`mjxgait.body.muscle.MuscleParams` of the k compliant muscles.
    """

    name: str
    path: Path
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    timestep: float
    muscle_actuator_ids: np.ndarray
    muscle_act_adr: np.ndarray
    joint_qpos: np.ndarray
    joint_qvel: np.ndarray
    pelvis_qpos: np.ndarray
    pelvis_qvel: np.ndarray
    heel_touch_adr: np.ndarray
    toe_touch_adr: np.ndarray
    lopt: np.ndarray
    lslack: np.ndarray
    fmax: np.ndarray
    pennation: np.ndarray
    body_weight: float
    stand_qpos: np.ndarray
    pelvis_body: int
    pelvis_ipos: np.ndarray
    foot_geoms: np.ndarray
    vmax: np.ndarray
    muscle_model: object
    compliant: np.ndarray
    compliant_force_ids: np.ndarray
    compliant_tendon_ids: np.ndarray
    muscle_force_ids: np.ndarray
    muscle_params: msl.MuscleParams

    def standing_qpos(self) -> np.ndarray:
        """(nq,) qpos of the "stand" keyframe (feet flat on the floor, 1 mm penetration)."""
        return self.stand_qpos.copy()

    @property
    def joint_range(self) -> np.ndarray:
        """(6, 2) lower/upper joint limits [rad] in JOINT_NAMES order (``jnt_range``)."""
        jid = [int(np.nonzero(self.mj_model.jnt_qposadr == a)[0][0]) for a in self.joint_qpos]
        return np.asarray(self.mj_model.jnt_range[jid], np.float32)

    @property
    def segment_lengths(self) -> tuple[float, float]:
        """(thigh, shank) [m]: hip -> knee and knee -> ankle joint offsets of the right leg."""
        return segment_lengths(self.mj_model)

    @property
    def facts(self) -> "BodyFacts":
        """:class:`BodyFacts` of this model (what a controller takes from it)."""
        return facts_of(self.mj_model)

    @property
    def harness_anchor_height(self) -> float:
        """Default harness rail height [m]: standing pelvis height + 0.7 m rest length +
        0.03 m pre-stretch (150 N, about 20 % of body weight at the standing pose)."""
        return float(self.stand_qpos[self.pelvis_qpos[1]]) + 0.7 + 0.03

    def make_data(self, qpos=None, qvel=None) -> mjx.Data:
        """``mjx.Data`` at ``qpos`` (default: standing keyframe) and ``qvel`` (default 0)
        with the derived fields (actuator lengths, sensors, contacts) of a forward pass.
        Concrete inputs: MuJoCo C ``mj_forward`` + ``mjx.put_data`` (instant). Traced
        inputs (inside jit/vmap): ``mjx.forward``. Both give the same pytree structure."""
        q = self.stand_qpos if qpos is None else qpos
        if not any(isinstance(x, jax.core.Tracer) for x in (q, qvel)):
            d = mujoco.MjData(self.mj_model)
            d.qpos[:] = np.asarray(q, np.float64)
            if qvel is not None:
                d.qvel[:] = np.asarray(qvel, np.float64)
            mujoco.mj_forward(self.mj_model, d)
            return mjx.put_data(self.mj_model, d, device=local_device(), impl="jax")
        d = mjx.make_data(self.mjx_model, device=local_device(), impl="jax")
        d = d.replace(qpos=jnp.asarray(q, d.qpos.dtype))
        if qvel is not None:
            d = d.replace(qvel=jnp.asarray(qvel, d.qvel.dtype))
        return _forward(self.mjx_model, d)


def body_weight(mj_model) -> float:
    """Total mass * G [N] of a MuJoCo model (the unit of every GRF sensor, :func:`sensors`)."""
    return float(np.sum(mj_model.body_mass) * G)


def segment_lengths(mj_model) -> tuple[float, float]:
    """(thigh, shank) [m] of a gait2d model: the offsets of the bodies ``tibia_r`` (knee) in
    the femur and ``calcn_r`` (ankle) in the tibia."""
    ids = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("tibia_r", "calcn_r")]
    return tuple(float(np.linalg.norm(mj_model.body_pos[i])) for i in ids)


@dataclass(frozen=True)
class BodyFacts:
    """Facts of a model that controllers and analyses take from it (whoever builds a
    controller passes them, :func:`mjxgait.spinal.registry.make`): body_weight [N]; thigh and
    shank length [m] (:func:`segment_lengths`); knee_in_femur, ankle_in_tibia: (forward, up)
    [m] offsets of the bodies tibia_r in femur_r and calcn_r (the ankle) in tibia_r;
    hip_from_com: (forward, up) [m] of femur_r in the pelvis minus the pelvis COM
    (:attr:`GaitModel.pelvis_ipos`, float32). See :func:`facts_of`."""

    body_weight: float
    thigh: float
    shank: float
    knee_in_femur: tuple[float, float]
    ankle_in_tibia: tuple[float, float]
    hip_from_com: tuple[float, float]


def facts_of(mj_model) -> BodyFacts:
    """:class:`BodyFacts` of a MuJoCo model (:attr:`GaitModel.facts` of a loaded one)."""
    femur, tibia, calcn, pelvis = _ids(mj_model, mujoco.mjtObj.mjOBJ_BODY, ("femur_r", "tibia_r", "calcn_r", "pelvis"))
    pos = np.asarray(mj_model.body_pos, float)
    com = np.asarray(mj_model.body_ipos[pelvis].astype(np.float32), float)   # as GaitModel.pelvis_ipos
    xz = lambda v: (float(v[0]), float(v[2]))                                   # noqa: E731
    return BodyFacts(body_weight(mj_model), *segment_lengths(mj_model), xz(pos[tibia]), xz(pos[calcn]),
                     xz(pos[femur] - com))


@functools.lru_cache(maxsize=8)
def body_facts(name_or_path: str | Path) -> BodyFacts:
    """:class:`BodyFacts` of ``models/<name>.xml`` (MuJoCo C model only, no MJX copy; cached).
    gait2d (H0918): 731.15 N (74.53 kg), thigh 0.396 m, shank 0.43 m."""
    return facts_of(mujoco.MjModel.from_xml_path(str(_resolve(name_or_path))))


def _ids(m, objtype, names) -> np.ndarray:
    out = []
    for n in names:
        i = mujoco.mj_name2id(m, objtype, n)
        if i < 0:
            raise ValueError(f"model lacks {objtype.name} {n!r}")
        out.append(i)
    return np.asarray(out, np.int32)


def compliant_names(names) -> tuple[str, ...]:
    """Full muscle names (``soleus_r``) of ``names``, each a full name or a base name
    (``soleus`` = both legs); ``("all",)`` = every muscle. Raises ValueError for others."""
    out = []
    for n in names:
        hits = list(MUSCLE_NAMES) if n == "all" else [m for m in MUSCLE_NAMES if m == n or m.rsplit("_", 1)[0] == n]
        if not hits:
            bases = sorted({m.rsplit("_", 1)[0] for m in MUSCLE_NAMES})
            raise ValueError(f"unknown muscle {n!r}; known: 'all', {bases} or a name with _r/_l")
        out += [h for h in hits if h not in out]
    return tuple(m for m in MUSCLE_NAMES if m in out)


def _with_force_actuators(path: Path, names: tuple[str, ...]) -> mujoco.MjModel:
    """The model at ``path`` with the muscles ``names`` made force-free (gain 0, no passive
    bias; MuJoCo still integrates their activation, Eq. 3.1) and one force actuator
    ``<name>_force`` (ctrl = tendon force, unlimited) per muscle on the same tendon."""
    spec = mujoco.MjSpec.from_file(str(path))
    by_name = {a.name: a for a in spec.actuators}
    for n in names:
        a = by_name[n]
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.gainprm = [0.0] * len(a.gainprm)
        a.biastype = mujoco.mjtBias.mjBIAS_NONE
        a.biasprm = [0.0] * len(a.biasprm)
        f = spec.add_actuator()
        f.name, f.target = f"{n}_force", a.target
        f.trntype = mujoco.mjtTrn.mjTRN_TENDON
        f.gaintype, f.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_NONE
        f.gainprm = [1.0] + [0.0] * (len(f.gainprm) - 1)
        f.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec.compile()


def load_model(name_or_path: str | Path = "gait2d", *, timestep: float | None = None,
               iterations: int | None = None, ls_iterations: int | None = None,
               integrator: str | None = None, muscle_model: str = "rigid",
               compliant: tuple[str, ...] = (), tendon_strain: float = 0.049,
               fiber_damping: float = 0.01, slope_deg: float = 0.0) -> GaitModel:
    """Load a model by name (``models/<name>.xml``) or path; override solver options.

    ``integrator``: "Euler" (default in gait2d, the MJX-correct choice for muscles) or
    "RK4"/"implicitfast". ``muscle_model``: "rigid" (MuJoCo's muscles) or a registered
    :mod:`mjxgait.body.muscle` model for the muscles ``compliant`` (names as in
    :func:`compliant_names`; empty = all), with the tendon strain at F_max and the fibre
    damping [-] given. ``slope_deg``: a ground slope (> 0 uphill) made by tilting gravity
    in the sagittal plane, g = 9.81 (-sin s, 0, -cos s): for the planar model on its flat
    floor this is walking up (or down) an incline, the floor's frame being the slope's.
    Raises FileNotFoundError for a missing file.
    """
    path = _resolve(name_or_path)
    model = msl.make_muscle_model(muscle_model)
    names = compliant_names(compliant or ("all",)) if model.external else ()
    m0 = mujoco.MjModel.from_xml_path(str(path))     # muscle constants come from the file
    m = _with_force_actuators(path, names) if names else m0
    if timestep:
        m.opt.timestep = float(timestep)
    if iterations:
        m.opt.iterations = int(iterations)
    if ls_iterations:
        m.opt.ls_iterations = int(ls_iterations)
    if integrator:
        m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    if slope_deg:
        g = float(np.linalg.norm(m.opt.gravity))
        s = np.deg2rad(slope_deg)
        m.opt.gravity[:] = (-g * np.sin(s), 0.0, -g * np.cos(s))
    O = mujoco.mjtObj
    act = _ids(m, O.mjOBJ_ACTUATOR, MUSCLE_NAMES)
    jnt = _ids(m, O.mjOBJ_JOINT, JOINT_NAMES)
    pel = _ids(m, O.mjOBJ_JOINT, ("pelvis_tx", "pelvis_tz", "pelvis_tilt"))
    sens = {n: _ids(m, O.mjOBJ_SENSOR, (f"{n}_r", f"{n}_l")) for n in ("heel", "toe")}
    lr = m0.actuator_lengthrange[act]
    rng = m0.actuator_gainprm[act, :2]
    lopt = (lr[:, 1] - lr[:, 0]) / (rng[:, 1] - rng[:, 0])
    lslack = lr[:, 0] - lopt * rng[:, 0]

    def numeric(name, default):
        i = mujoco.mj_name2id(m, O.mjOBJ_NUMERIC, name)
        if i < 0:
            return default
        a = m.numeric_adr[i]
        return np.asarray(m.numeric_data[a:a + m.numeric_size[i]])[act]

    pen = numeric("muscle_pennation", np.zeros(len(act)))
    fmax = numeric("muscle_fmax", m0.actuator_gainprm[act, 2] / np.cos(pen))
    key = mujoco.mj_name2id(m, O.mjOBJ_KEY, "stand")
    stand = m.key_qpos[key].copy() if key >= 0 else m.qpos0.copy()
    pelvis = mujoco.mj_name2id(m, O.mjOBJ_BODY, "pelvis")
    vmax = m0.actuator_gainprm[act, 6].astype(np.float32)
    comp = np.asarray([MUSCLE_NAMES.index(n) for n in names], np.int32)
    force_ids = _ids(m, O.mjOBJ_ACTUATOR, [f"{n}_force" for n in names]) if names else np.zeros(0, np.int32)
    force_of = act.copy()
    force_of[comp] = force_ids
    mp = msl.MuscleParams(*(np.asarray(x, np.float32)[comp] for x in (
        fmax, lopt, lslack, pen, vmax, np.full(len(act), tendon_strain), np.full(len(act), fiber_damping))))
    return GaitModel(
        name=path.stem, path=path, mj_model=m, mjx_model=mjx.put_model(m, device=local_device(), impl="jax"),
        timestep=float(m.opt.timestep), muscle_actuator_ids=act,
        muscle_act_adr=np.asarray(m.actuator_actadr[act] + m.actuator_actnum[act] - 1, np.int32),
        joint_qpos=m.jnt_qposadr[jnt].astype(np.int32), joint_qvel=m.jnt_dofadr[jnt].astype(np.int32),
        pelvis_qpos=m.jnt_qposadr[pel].astype(np.int32), pelvis_qvel=m.jnt_dofadr[pel].astype(np.int32),
        heel_touch_adr=m.sensor_adr[sens["heel"]].astype(np.int32),
        toe_touch_adr=m.sensor_adr[sens["toe"]].astype(np.int32),
        lopt=lopt.astype(np.float32), lslack=lslack.astype(np.float32),
        fmax=np.asarray(fmax, np.float32), pennation=np.asarray(pen, np.float32),
        body_weight=body_weight(m), stand_qpos=stand,
        pelvis_body=int(pelvis), pelvis_ipos=m.body_ipos[pelvis].astype(np.float32),
        foot_geoms=_ids(m, O.mjOBJ_GEOM, ("heel_r", "toe_r", "heel_l", "toe_l")),
        vmax=vmax, muscle_model=model, compliant=comp, compliant_force_ids=force_ids,
        compliant_tendon_ids=m.actuator_trnid[act[comp], 0].astype(np.int32),
        muscle_force_ids=force_of, muscle_params=mp)


# --- readouts -----------------------------------------------------------------------------
def actuator_velocity(data) -> jax.Array:
    """(nu,) actuator velocities of ``data`` (mjx 3.17 keeps them in ``data._impl``; direct
    access is deprecated)."""
    impl = getattr(data, "_impl", None)
    return impl.actuator_velocity if impl is not None and hasattr(impl, "actuator_velocity") \
        else data.actuator_velocity


def sensors(gm: GaitModel, data: mjx.Data, fiber: msl.MuscleOut | None = None) -> Sensors:
    """Afferent signals of one candidate (thesis §3.4.2), units as in :class:`Sensors`:
    fibre length [lopt], lengthening velocity [lopt/s], tension / Fmax, vertical heel/toe
    touch forces / body weight, trunk lean = -pelvis tilt [rad] (torso welded to the
    pelvis), joint angles [rad] and velocities [rad/s], pelvis origin [m]. Rigid muscles:
    fibre length (l_MT - lslack)/lopt and the MTU velocity; the compliant ones (``fiber``,
    their :class:`~mjxgait.body.muscle.MuscleOut`): the fibre's own length and velocity."""
    a = gm.muscle_actuator_ids
    lopt = jnp.asarray(gm.lopt)
    pq, pv = gm.pelvis_qpos, gm.pelvis_qvel
    length = (data.actuator_length[a] - gm.lslack) / lopt
    velocity = actuator_velocity(data)[a] / lopt
    if fiber is not None and len(gm.compliant):
        c = gm.compliant
        length = length.at[c].set(fiber.fiber_length)
        velocity = velocity.at[c].set(fiber.fiber_velocity / lopt[c])
    return Sensors(
        muscle_length=length,
        muscle_velocity=velocity,
        muscle_force=jnp.maximum(-data.actuator_force[gm.muscle_force_ids], 0.0) / gm.fmax,
        grf_heel=data.sensordata[gm.heel_touch_adr] / gm.body_weight,
        grf_toe=data.sensordata[gm.toe_touch_adr] / gm.body_weight,
        trunk_angle=-data.qpos[pq[2]],
        trunk_angvel=-data.qvel[pv[2]],
        joint_angle=data.qpos[gm.joint_qpos],
        joint_vel=data.qvel[gm.joint_qvel],
        pelvis_pos=data.qpos[pq[:2]],
        pelvis_vel=data.qvel[pv[:2]],
    )


def muscle_power(gm: GaitModel, data: mjx.Data) -> jax.Array:
    """(18,) mechanical power of each muscle-tendon unit [W] = tension * shortening speed
    (MuJoCo: actuator_force <= 0 is the pull, actuator_velocity > 0 lengthening, so
    P = actuator_force * actuator_velocity; > 0 while doing positive work)."""
    return data.actuator_force[gm.muscle_force_ids] * actuator_velocity(data)[gm.muscle_actuator_ids]
