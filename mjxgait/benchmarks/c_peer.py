"""MuJoCo C peers of the MJX rollout in ``python -m mjxgait.bench`` (all host cores).

* :func:`bench_c` -- open loop: ``mujoco.rollout`` of the whole duration with the open-loop
  controller's excitation precomputed (no controller cost: a generous baseline).
* :func:`bench_c_closed_loop` -- the same closed-loop controller as the MJX rollout: per
  control tick, ``mujoco.rollout`` (nthread = host cores, a batch of states) advances every
  candidate by ``control_dt / timestep`` physics steps, then the config's JAX controller
  (jitted, vmapped, on the CPU backend) computes the next excitations from the sensors
  read from the C results (:func:`c_sensors`), and this repeats.

The C model for the closed loop is the config's model plus readout-only sensors
(``actuatorpos``/``actuatorvel``/``actuatorfrc`` of the 18 muscles, ``subtreecom`` of the
pelvis), added through ``MjSpec``: sensors do not feed back into the dynamics, and
``mujoco.rollout`` returns per candidate only ``state`` (post-step qpos/qvel/act) and
``sensordata`` (computed in the step's ``mj_forward``, i.e. before its integration --
the same one-step lag as the MJX readouts after ``mjx.step``, see :mod:`mjxgait.body.model`).
The harness wrench (when enabled) is computed from the tick's start state and held for the
tick (``control_spec`` with ``XFRC_APPLIED``); MJX recomputes it every physics step.
Fall freezing is not replicated (throughput peer: every candidate runs to the end).
"""
from __future__ import annotations

import functools
import os
import time

import numpy as np

from mjxgait.core.types import MUSCLE_NAMES, Sensors


def bench_c(ex, batch: int, nthread: int) -> dict:
    """MuJoCo C, ``mujoco.rollout`` on ``nthread`` threads, open-loop excitation (default
    open-loop parameters) on the same model and solver settings."""
    import jax.numpy as jnp
    import mujoco
    from mujoco import rollout

    from mjxgait.spinal.openloop import OpenLoopController
    from mjxgait.body.sim import initial_data

    m = ex.gm.mj_model
    n_steps = int(round(ex.sim_cfg.duration_s / m.opt.timestep))
    ol = OpenLoopController(dt=ex.sim_cfg.control_dt)
    p = jnp.asarray(ol.spec.defaults())
    ts = np.arange(n_steps) * m.opt.timestep
    u = np.stack([np.asarray(ol.step(p, (), None, float(t))[1]) for t in ts[:: max(1, int(round(ol.dt / m.opt.timestep)))]])
    u = np.repeat(u, int(round(ol.dt / m.opt.timestep)), axis=0)[:n_steps]
    ctrl = np.zeros((n_steps, m.nu))
    ctrl[:, ex.gm.muscle_actuator_ids] = u
    d = mujoco.MjData(m)
    d.qpos[:] = ex.gm.standing_qpos()
    d.qvel[:] = np.asarray(initial_data(ex.gm, ex.sim_cfg).qvel)
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    init = np.tile(s0, (batch, 1))
    ctrls = np.tile(ctrl[None], (batch, 1, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, init[:nthread], ctrls[:nthread, :10])        # warm-up
        t0 = time.perf_counter()
        state, _ = r.rollout(m, datas, init, ctrls)
        t = time.perf_counter() - t0
    return {"batch": batch, "threads": nthread, "wall_s": t, "env_steps_s": batch * n_steps / t,
            "sim_s_per_s": batch * ex.sim_cfg.duration_s / t,
            "finite": bool(np.all(np.isfinite(state)))}


class CReadout:
    """The C model with readout sensors and the slices of ``state``/``sensordata`` that
    :func:`c_sensors` needs (built once per GaitModel)."""

    def __init__(self, gm):
        import mujoco
        spec = mujoco.MjSpec.from_file(str(gm.path))
        S, O = mujoco.mjtSensor, mujoco.mjtObj
        for kind, typ in (("len", S.mjSENS_ACTUATORPOS), ("vel", S.mjSENS_ACTUATORVEL),
                          ("frc", S.mjSENS_ACTUATORFRC)):
            for name in MUSCLE_NAMES:
                spec.add_sensor(name=f"_bench_{kind}_{name}", type=typ, objtype=O.mjOBJ_ACTUATOR,
                                objname=name)
        spec.add_sensor(name="_bench_subtreecom", type=S.mjSENS_SUBTREECOM, objtype=O.mjOBJ_BODY,
                        objname="pelvis")
        m = spec.compile()
        src = gm.mj_model
        for f in ("timestep", "iterations", "ls_iterations", "integrator", "disableflags",
                  "enableflags", "cone", "solver", "tolerance", "ls_tolerance", "noslip_iterations"):
            setattr(m.opt, f, getattr(src.opt, f))
        if m.nsensordata <= src.nsensordata or not np.allclose(m.actuator_lengthrange, src.actuator_lengthrange):
            raise ValueError("readout model differs from the config's model")
        self.m, self.gm = m, gm
        adr = lambda n: int(m.sensor_adr[mujoco.mj_name2id(m, O.mjOBJ_SENSOR, n)])   # noqa: E731
        self.len = np.array([adr(f"_bench_len_{n}") for n in MUSCLE_NAMES])
        self.vel = np.array([adr(f"_bench_vel_{n}") for n in MUSCLE_NAMES])
        self.frc = np.array([adr(f"_bench_frc_{n}") for n in MUSCLE_NAMES])
        self.com = adr("_bench_subtreecom") + np.arange(3)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        # FULLPHYSICS = time, qpos, qvel, act, warmstart, ... (mj_stateSize order)
        self.qpos = 1 + np.arange(m.nq)
        self.qvel = 1 + m.nq + np.arange(m.nv)
        self.act = 1 + m.nq + m.nv + np.arange(m.na)


def c_sensors(rd: CReadout, state: np.ndarray, sensordata: np.ndarray) -> Sensors:
    """:func:`mjxgait.body.model.sensors` on MuJoCo C results (numpy, any leading batch shape):
    ``state`` (..., FULLPHYSICS) after a step, ``sensordata`` (..., nsensordata) of that
    step. float32 leaves, units as :class:`~mjxgait.core.types.Sensors`."""
    gm = rd.gm
    q, v, sd = state[..., rd.qpos], state[..., rd.qvel], sensordata
    pq, pv = gm.pelvis_qpos, gm.pelvis_qvel
    f32 = lambda x: np.asarray(x, np.float32)     # noqa: E731
    return Sensors(
        muscle_length=f32((sd[..., rd.len] - gm.lslack) / gm.lopt),
        muscle_velocity=f32(sd[..., rd.vel] / gm.lopt),
        muscle_force=f32(np.maximum(-sd[..., rd.frc], 0.0) / gm.fmax),
        grf_heel=f32(sd[..., gm.heel_touch_adr] / gm.body_weight),
        grf_toe=f32(sd[..., gm.toe_touch_adr] / gm.body_weight),
        trunk_angle=f32(-q[..., pq[2]]), trunk_angvel=f32(-v[..., pv[2]]),
        joint_angle=f32(q[..., gm.joint_qpos]), joint_vel=f32(v[..., gm.joint_qvel]),
        pelvis_pos=f32(q[..., pq[:2]]), pelvis_vel=f32(v[..., pv[:2]]))


class _HarnessInput:
    """The fields of a data object that :func:`mjxgait.body.model.harness_wrench` reads."""

    def __init__(self, q, v, com, nbody, pelvis):
        import jax.numpy as jnp
        self.qpos, self.qvel, self.geom_xpos = q, v, None
        self.subtree_com = jnp.zeros((nbody, 3), com.dtype).at[pelvis].set(com)


@functools.lru_cache(maxsize=8)
def _readout(gm) -> CReadout:
    return CReadout(gm)


@functools.lru_cache(maxsize=8)
def _jitted(ex, nbody: int):
    """(init, step, wrench) of the experiment's controller and harness, jitted and vmapped
    (cached per experiment so repeated runs never recompile)."""
    import jax

    from mjxgait.body import model as mdl
    gm, ctrl, h = ex.gm, ex.ctrl, ex.sim_cfg.harness
    init = jax.jit(jax.vmap(ctrl.init))
    step = jax.jit(jax.vmap(lambda p, c, s, t: ctrl.step(p, c, s, t)[:2], in_axes=(0, 0, 0, None)))
    wrench = jax.jit(jax.vmap(lambda q, v, com: mdl.harness_wrench(
        gm, h, _HarnessInput(q, v, com, nbody, gm.pelvis_body))))
    return init, step, wrench


def closed_loop_c(ex, P, nthread: int | None = None, duration: float | None = None) -> dict:
    """Closed-loop rollout of full parameter vectors ``P`` (B, n_all) with MuJoCo C physics
    and the JAX controller on the CPU backend. Returns the per-tick joint angles
    (n_ticks, B, 6) and pelvis positions (n_ticks, B, 2) after each tick, the final state, and
    the wall time split into physics (C) and controller (JAX) parts."""
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import rollout

    from mjxgait.body.sim import initial_data
    gm, cfg = ex.gm, ex.sim_cfg
    rd = _readout(gm)
    m = rd.m
    nthread = nthread or os.cpu_count() or 1
    _, _, n_sub = cfg.counts(gm.timestep)
    n_ticks = int(round((duration or cfg.duration_s) / cfg.control_dt))
    cpu = jax.devices("cpu")[0]
    B = P.shape[0]
    d = mujoco.MjData(m)
    d0 = initial_data(gm, cfg)                     # the MJX start state (pose, speed)
    d.qpos[:] = np.asarray(d0.qpos, np.float64)
    d.qvel[:] = np.asarray(d0.qvel, np.float64)
    d.act[:] = np.asarray(d0.act, np.float64)
    mujoco.mj_forward(m, d)
    s0 = np.zeros(mujoco.mj_stateSize(m, rd.spec))
    mujoco.mj_getState(m, d, s0, rd.spec)
    state = np.tile(s0, (B, 1))
    sens = c_sensors(rd, state, np.tile(d.sensordata, (B, 1)))
    cspec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    ids, pel = gm.muscle_actuator_ids, gm.pelvis_body
    harness = cfg.harness
    init, step, wrench = _jitted(ex, m.nbody)
    with jax.default_device(cpu):
        Pc = jax.device_put(jnp.asarray(P, jnp.float32), cpu)
        cs = init(Pc)
        u_ctl = np.zeros((B, n_sub, m.nu + 6 * m.nbody))
        u_ctl[:, :, :m.nu] = np.asarray(d.ctrl)
        com = np.tile(d.subtree_com[pel], (B, 1))
        joints, pelvis = [], []
        t_phys = t_ctrl = 0.0
        datas = [mujoco.MjData(m) for _ in range(nthread)]
        with rollout.Rollout(nthread=nthread) as r:
            for k in range(n_ticks):
                t0 = time.perf_counter()
                cs, u = step(Pc, cs, sens, jnp.float32(k * cfg.control_dt))
                u = np.asarray(u)
                if harness.enabled:
                    w = np.asarray(wrench(state[:, rd.qpos], state[:, rd.qvel], com))
                t1 = time.perf_counter()
                u = np.clip(np.where(np.isfinite(u), u, 0.0), 0.0, 1.0)
                u_ctl[:, :, ids] = u[:, None, :]
                if harness.enabled:
                    u_ctl[:, :, m.nu + 6 * pel: m.nu + 6 * pel + 6] = w[:, None, :]
                st, sd = r.rollout(m, datas, state, u_ctl, control_spec=cspec, nstep=n_sub)
                state, sdl = st[:, -1], sd[:, -1]
                sens = c_sensors(rd, state, sdl)
                com = sdl[:, rd.com]
                t2 = time.perf_counter()
                t_ctrl += t1 - t0
                t_phys += t2 - t1
                joints.append(sens.joint_angle)
                pelvis.append(sens.pelvis_pos)
    return {"joint_angle": np.stack(joints), "pelvis_pos": np.stack(pelvis), "state": state,
            "physics_wall_s": t_phys, "controller_wall_s": t_ctrl, "n_ticks": n_ticks,
            "n_sub": n_sub, "threads": nthread, "duration_s": n_ticks * cfg.control_dt}


def bench_c_closed_loop(ex, batch: int, nthread: int, duration: float | None = None) -> dict:
    """Throughput of :func:`closed_loop_c` for ``batch`` candidates around the config's
    initial parameters (one short warm-up run first so the controller is compiled)."""
    import jax.numpy as jnp

    from mjxgait.benchmarks.common import thetas
    P = np.asarray(ex.expand(jnp.asarray(thetas(ex, batch))))
    closed_loop_c(ex, P, nthread, duration=2 * ex.sim_cfg.control_dt)        # compile
    t0 = time.perf_counter()
    out = closed_loop_c(ex, P, nthread, duration)
    t = time.perf_counter() - t0
    dur = out["duration_s"]
    return {"batch": batch, "threads": nthread, "wall_s": t, "duration_s": dur,
            "env_steps_s": batch * out["n_ticks"] * out["n_sub"] / t, "sim_s_per_s": batch * dur / t,
            "physics_wall_s": out["physics_wall_s"], "controller_wall_s": out["controller_wall_s"],
            "controller_share": out["controller_wall_s"] / t,
            "finite": bool(np.all(np.isfinite(out["state"]))),
            "controller_backend": "jax cpu (jit, vmap)", "physics": "mujoco.rollout per control tick"}
