"""MuJoCo C peers of the MJX rollout in ``python -m mjxgait.bench`` (all host cores).

* :func:`bench_c` -- open loop: ``mujoco.rollout`` of the whole duration with the open-loop
  controller's excitation precomputed (no controller cost: a generous baseline).
* :func:`bench_c_closed_loop` -- the same closed-loop system as the MJX rollout: a
  ``mujoco.batch.Batch`` (one ``mjSTATE_INTEGRATION`` row per candidate, threads over the
  candidates) advances every candidate by ``control_dt / timestep`` physics steps per
  control tick, then the config's JAX controller (jitted, vmapped, on the CPU backend)
  computes the next excitations, and this repeats.

One sensor readout: the C results are moved into an ``mjx.Data`` (the fields that
:func:`mjxgait.body.model.sensors` and :func:`~mjxgait.body.harness.apply_harness` read,
found by tracing them, :func:`readout_fields`) and those package functions compute the
sensors and the harness wrench; nothing is re-implemented here, so ``harness.follow`` =
"com", "pelvis" and "feet" all work. As with ``mjx.step`` (and ``mj_step``), the derived
fields after a step (lengths, forces, touch sensors, COM, foot positions) belong to the
state before its last substep and qpos/qvel/act to the state after it; the harness wrench
is recomputed before every physics step, as in the MJX rollout.

The 0.10-rad closed-loop gap at 50 ms of the earlier peer had two causes (measured on the
bench default, muscle8 + harness, 2 candidates, CPU). (1) Hidden state: ``mujoco.rollout``
restarts every call from ``mjSTATE_FULLPHYSICS``, which lacks the solver warm start
(``qacc_warmstart``); restarting each 5-ms tick from a stale one moves C's own joint angles
by 0.007 rad after one tick and up to 0.03 rad within 50 ms (open loop, C against C).
``Batch`` keeps the warm start in its ``mjSTATE_INTEGRATION`` rows. With it the peer
follows the MJX rollout to 4e-7 rad for the first 20 ms. (2) The solver: gait2d runs one
Newton iteration with 4 line-search steps (``opt.iterations = 1``, ``ls_iterations = 4``).
That unconverged contact solve is not the same in MJX (f32, its own line search) and in C
(f64), so the touch forces differ. The controller's thresholds then amplify the
difference: 0.0075 / 0.08 / 0.13 rad at 30 / 40 / 50 ms. With a converged solver
(``sim.iterations = sim.ls_iterations = 30``) the closed loop agrees to 3.6e-7 rad over
50 ms, so the readout and the loop are exact and the rest is the solver.
tests/test_bench_c.py asserts both. Fall freezing is not replicated
(throughput peer: every candidate runs to the end); compliant muscles and pushes are not
supported (ValueError).
"""
from __future__ import annotations

import functools
import os
import time

import numpy as np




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


@functools.lru_cache(maxsize=8)
def _template(gm):
    """``mjx.Data`` of the config's model (C zeros, put once): the non-read leaves."""
    import mujoco
    from mujoco import mjx
    return mjx.put_data(gm.mj_model, mujoco.MjData(gm.mj_model), impl="jax")


def _readout_fn(gm, harness):
    """``d -> (Sensors, (6,) harness wrench on the pelvis [N, N m])`` of one candidate:
    :func:`mjxgait.body.model.sensors` and :func:`~mjxgait.body.harness.apply_harness`."""
    from mjxgait.body import model as mdl
    from mjxgait.body.harness import apply_harness

    def readout(d):
        w = apply_harness(gm, harness, d).xfrc_applied[gm.pelvis_body]
        return mdl.sensors(gm, d), w
    return readout


def _leaf_names(d) -> list[str]:
    """Names of the leaves of an ``mjx.Data`` (``qpos``, ``_impl.actuator_velocity``, ...)."""
    import jax
    paths, _ = jax.tree_util.tree_flatten_with_path(d)
    return [".".join(str(getattr(k, "name", k)) for k in p) for p, _ in paths]


@functools.lru_cache(maxsize=8)
def readout_fields(gm, harness) -> tuple[str, ...]:
    """The ``mjx.Data`` leaves that the readout reads (traced: a leaf is read when the
    readout's jaxpr uses it), as leaf names; each must be an MjData field of the same
    name and size, else ValueError (a readout MuJoCo C cannot feed)."""
    import jax
    from mujoco import batch as mjbatch
    d = _template(gm)
    leaves, tree = jax.tree_util.tree_flatten(d)
    fn = _readout_fn(gm, harness)
    jx = jax.make_jaxpr(lambda *ls: fn(jax.tree_util.tree_unflatten(tree, ls)))(*leaves).jaxpr
    used = {id(v) for e in jx.eqns for v in e.invars} | {id(v) for v in jx.outvars}
    out = []
    for name, var, leaf in zip(_leaf_names(d), jx.invars, leaves):
        if id(var) not in used:
            continue
        field = name.split(".")[-1]
        if field not in mjbatch.DATA_FIELDS:
            raise ValueError(f"the readout reads mjx.Data.{name}, which MuJoCo C does not provide")
        out.append(name)
    return tuple(out)


@functools.lru_cache(maxsize=8)
def _jitted(ex):
    """(init, step, readout, wrench) of the experiment's controller and readout, jitted and
    vmapped (cached per experiment so repeated runs never recompile). ``readout(*fields)``
    takes the (B, ...) arrays of :func:`readout_fields` in that order; ``wrench(*fields)``
    is its harness wrench alone (XLA drops the sensors: the substeps between ticks)."""
    import jax
    import jax.numpy as jnp

    gm, ctrl, h = ex.gm, ex.ctrl, ex.sim_cfg.harness
    d0 = _template(gm)
    names = readout_fields(gm, h)
    leaves0, tree = jax.tree_util.tree_flatten(d0)
    index = {n: i for i, n in enumerate(_leaf_names(d0))}
    fn = _readout_fn(gm, h)

    def one(*fields):
        leaves = list(leaves0)
        for n, x in zip(names, fields):
            i = index[n]
            leaves[i] = jnp.reshape(x, leaves0[i].shape).astype(leaves0[i].dtype)
        return fn(jax.tree_util.tree_unflatten(tree, leaves))

    init = jax.jit(jax.vmap(ctrl.init))
    step = jax.jit(jax.vmap(lambda p, c, s, t: ctrl.step(p, c, s, t)[:2], in_axes=(0, 0, 0, None)))
    return init, step, jax.jit(jax.vmap(one)), jax.jit(jax.vmap(lambda *f: one(*f)[1]))


def bind_readout(ex, sim, wrench_only: bool = False):
    """``() -> (Sensors, (B, 6) harness wrench)`` of the ``mujoco.batch.Batch`` ``sim``'s
    current fields through the package's readout, or ``() -> (B, 6) wrench`` with
    ``wrench_only`` (binds them now, so call this before the batch's next call: a field
    bound between calls is zero until then)."""
    fields = [sim.bind(n.split(".")[-1]) for n in readout_fields(ex.gm, ex.sim_cfg.harness)]
    fn = _jitted(ex)[3 if wrench_only else 2]
    return lambda: fn(*[np.asarray(f) for f in fields])


def closed_loop_c(ex, P, nthread: int | None = None, duration: float | None = None) -> dict:
    """Closed-loop rollout of full parameter vectors ``P`` (B, n_all) with MuJoCo C physics
    (``mujoco.batch``) and the JAX controller and readout on the CPU backend. Returns the
    per-tick joint angles (n_ticks, B, 6) [rad] and pelvis positions (n_ticks, B, 2) [m]
    after each tick, the final ``mjSTATE_INTEGRATION`` rows (B, nstate), and the wall
    time split into physics (C) and controller + readout (JAX) parts [s]."""
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import batch as mjbatch
    from mujoco import mjx

    from mjxgait.body.sim import initial_data
    gm, cfg = ex.gm, ex.sim_cfg
    if len(gm.compliant) or cfg.push:
        raise ValueError("the C peer supports rigid-tendon muscles without pushes only")
    m = gm.mj_model
    nthread = nthread or os.cpu_count() or 1
    _, _, n_sub = cfg.counts(gm.timestep)
    n_ticks = int(round((duration or cfg.duration_s) / cfg.control_dt))
    cpu = jax.devices("cpu")[0]
    B = P.shape[0]
    d = mjx.get_data(m, initial_data(gm, cfg))     # the MJX start state (pose, speed, warm start)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    s0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    sim = mjbatch.Batch(m, nsim=B, nthread=nthread)
    sim.state[:] = s0
    read, read_wrench = bind_readout(ex, sim), bind_readout(ex, sim, wrench_only=True)
    sim.forward()                                  # derived fields of the start state
    ctrl, xfrc = sim.bind("ctrl"), sim.bind("xfrc_applied")
    ids, pel, harness = gm.muscle_actuator_ids, gm.pelvis_body, cfg.harness.enabled
    init, step = _jitted(ex)[:2]
    per_call = 1 if harness else n_sub             # harness: wrench before every physics step
    with jax.default_device(cpu):
        Pc = jax.device_put(jnp.asarray(P, jnp.float32), cpu)
        cs = init(Pc)
        sens, w = read()
        joints, pelvis = [], []
        t_phys = t_ctrl = 0.0
        for k in range(n_ticks):
            t0 = time.perf_counter()
            cs, u = step(Pc, cs, sens, jnp.float32(k * cfg.control_dt))
            u = np.asarray(u)
            ok = np.all(np.isfinite(u), axis=1, keepdims=True)   # as the MJX tick: all or none
            ctrl[:, ids] = np.clip(np.where(ok, u, 0.0), 0.0, 1.0)
            for j in range(0, n_sub, per_call):
                t1 = time.perf_counter()
                if harness:
                    xfrc[:, pel] = np.asarray(w)
                sim.step(nstep=per_call)
                t2 = time.perf_counter()
                if j + per_call < n_sub:           # inside the tick: only the wrench moves
                    w = read_wrench()
                else:                              # the tick's end: sensors for the controller
                    sens, w = read()
                t_phys += t2 - t1
            t_ctrl += time.perf_counter() - t0
            joints.append(np.asarray(sens.joint_angle))
            pelvis.append(np.asarray(sens.pelvis_pos))
    return {"joint_angle": np.stack(joints), "pelvis_pos": np.stack(pelvis), "state": sim.state.copy(),
            "physics_wall_s": t_phys, "controller_wall_s": t_ctrl - t_phys, "n_ticks": n_ticks,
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
            "controller_backend": "jax cpu (jit, vmap)", "physics": "mujoco.batch, stepped per control tick (per physics step with the harness)"}
