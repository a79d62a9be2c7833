"""The start state of a rollout (MuJoCo C, before the MJX transfer): the posture
(``sim.init_pose``: the "stand" keyframe or :data:`WALK_POSE`), the initial forward speed,
and a named :class:`InitState` over them (``sim.init_state``: joint positions / velocities /
activations, and SCONE's FixTkState pelvis height for a foot load)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from mjxgait.body import model as mdl
from mjxgait.core.schema import SimSection, meta_of


class StartSettings(Protocol):
    """What the start state reads of a :class:`mjxgait.body.sim.SimConfig`."""
    init_pose: str
    init_speed: float
    init_state: "InitState | None"


#: Mid-stride start "walk" [rad], OpenSim signs: the shipped human reference cycle
#: (mjxgait/data/reference_default.npz, Falisse et al. 2019 subject 1, 11-stride mean) at
#: phase 0 = right initial contact, rounded to 0.1 deg; trunk upright as in "stand".
WALK_POSE: dict[str, float] = {
    "hip_r": 0.4765, "knee_r": -0.2129, "ankle_r": 0.0646,      # 27.3, -12.2, 3.7 deg
    "hip_l": -0.2862, "knee_l": -0.2391, "ankle_l": 0.2391,     # -16.4, -13.7, 13.7 deg
    "pelvis_tilt": 0.0,
}
INIT_POSES: tuple[str, ...] = meta_of(SimSection, "init_pose")["choices"]      # the schema's
CONTACT_PENETRATION = 0.001     # [m] lowest foot sphere below the floor, as in the stand key


def pose_qpos(gm: "mdl.GaitModel", pose: str = "stand") -> np.ndarray:
    """(nq,) start posture: the "stand" keyframe, or :data:`WALK_POSE` with the pelvis height
    set so that the lowest foot contact sphere sinks :data:`CONTACT_PENETRATION` into z = 0."""
    q = gm.standing_qpos()
    if pose == "stand":
        return q
    if pose not in INIT_POSES:
        raise ValueError(f"unknown init pose {pose!r}; known: {INIT_POSES}")
    m = gm.mj_model
    for name, v in WALK_POSE.items():
        q[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = v
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    low = np.min(d.geom_xpos[gm.foot_geoms, 2] - m.geom_size[gm.foot_geoms, 0])
    q[gm.pelvis_qpos[1]] -= low + CONTACT_PENETRATION
    return q


@dataclass(frozen=True)
class InitState:
    """A start state by name (hashable): ``qpos`` / ``qvel`` ((joint, value), ...) over the
    ``init_pose`` posture and the ``init_speed`` start, ``activation`` ((muscle, a), ...)
    (others keep the model's initial activation), and ``contact_load`` > 0: the pelvis
    height is then moved until the total foot contact force |F| is that fraction of body
    weight, to SCONE's 10 % (``initial_load``, FixTkState: the named pelvis height is the
    search's start), 0 = keep the named height. ``source``: where the numbers came from."""

    qpos: tuple = ()
    qvel: tuple = ()
    activation: tuple = ()
    contact_load: float = 0.0
    source: str = ""

    @classmethod
    def from_dict(cls, doc: dict, source: str = "") -> "InitState":
        """From ``{"qpos": {joint: value}, "qvel": {...}, "activation": {muscle: a},
        "contact_load": x}`` (a JSON file's content; other keys are ignored)."""
        def pairs(key):
            v = doc.get(key, {})
            if not isinstance(v, dict) or not all(isinstance(x, (int, float)) and np.isfinite(x) for x in v.values()):
                raise ValueError(f"init state {source}: {key!r} must map names to finite numbers")
            return tuple((str(k), float(x)) for k, x in v.items())
        load = doc.get("contact_load", 0.0)
        if not isinstance(load, (int, float)) or not 0.0 <= load <= 5.0:
            raise ValueError(f"init state {source}: contact_load must be in [0, 5] BW, got {load!r}")
        return cls(pairs("qpos"), pairs("qvel"), pairs("activation"), float(load), source)

    @classmethod
    def load(cls, path) -> "InitState":
        import json
        from pathlib import Path
        return cls.from_dict(json.loads(Path(path).read_text()), str(path))


def ids_of(m, objtype, names, what: str) -> list[int]:
    ids = [mujoco.mj_name2id(m, objtype, n) for n in names]
    bad = [n for n, i in zip(names, ids) if i < 0]
    if bad:
        raise ValueError(f"init state: unknown {what} {bad}")
    return ids


def contact_load(gm: "mdl.GaitModel", d: mujoco.MjData) -> float:
    """Total |contact force| [BW] of the foot spheres in ``d`` (after ``mj_forward``):
    the norm of each contact's normal + friction force, summed (SCONE's leg load)."""
    m, feet, total, f6 = gm.mj_model, set(int(g) for g in gm.foot_geoms), 0.0, np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if c.geom1 in feet or c.geom2 in feet:
            mujoco.mj_contactForce(m, d, i, f6)
            total += float(np.linalg.norm(f6[:3]))
    return total / gm.body_weight


def init_state_mjdata(gm: "mdl.GaitModel", cfg: StartSettings) -> mujoco.MjData:
    """MuJoCo C data of the start state (:func:`initial_data` without the MJX transfer)."""
    m = gm.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = pose_qpos(gm, cfg.init_pose)
    d.qvel[:] = 0.0
    d.qvel[gm.pelvis_qvel[0]] = cfg.init_speed
    st = cfg.init_state
    if st is not None:
        O = mujoco.mjtObj
        for (name, v), j in zip(st.qpos, ids_of(m, O.mjOBJ_JOINT, [n for n, _ in st.qpos], "joint(s)")):
            d.qpos[m.jnt_qposadr[j]] = v
        for (name, v), j in zip(st.qvel, ids_of(m, O.mjOBJ_JOINT, [n for n, _ in st.qvel], "joint(s)")):
            d.qvel[m.jnt_dofadr[j]] = v
        for (name, v), a in zip(st.activation, ids_of(m, O.mjOBJ_ACTUATOR, [n for n, _ in st.activation],
                                                       "muscle(s)")):
            if m.actuator_actadr[a] >= 0:
                d.act[m.actuator_actadr[a]] = v
        if st.contact_load > 0:
            iz = gm.pelvis_qpos[1]

            def load_at(z):
                d.qpos[iz] = z
                mujoco.mj_forward(m, d)
                return contact_load(gm, d)
            # SCONE's FixTkState (sconeopensim3/ModelOpenSim3.cpp at 02840feee25d): up in
            # 0.1-m steps while loaded above the target, down in 0.1-m steps until above it,
            # then bisection until within 10 % of the target (fix_accuracy 0.1)
            thr, top = st.contact_load, float(d.qpos[iz])
            while load_at(top) > thr:
                top += 0.1
            bottom = top - 0.1
            while load_at(bottom) <= thr:
                bottom -= 0.1
            for _ in range(100):
                mid = 0.5 * (top + bottom)
                f = load_at(mid)
                if abs(f - thr) / thr <= 0.1:
                    break
                if f > thr:
                    bottom = mid
                else:
                    top = mid
            d.qpos[iz] = mid
    mujoco.mj_forward(m, d)
    return d
