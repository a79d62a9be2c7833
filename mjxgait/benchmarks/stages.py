"""Per-stage profile of ``mjx.step`` (``python -m mjxgait.bench --profile-stages``).

``mjx.step`` (mujoco-mjx ``_src/forward.py``, impl="jax") is ``forward`` then the
integrator; ``forward`` runs, in this order, ``fwd_position`` (smooth.kinematics, com_pos,
camlight, tendon, crb, tendon_armature, factor_m, collision_driver.collision,
constraint.make_constraint, smooth.transmission), sensor.sensor_pos, ``fwd_velocity``,
sensor.sensor_vel, ``fwd_actuation``, ``fwd_acceleration``, solver.solve (skipped when the
model has no constraint rows) and sensor.sensor_acc; the Euler step is ``forward.euler``.
:data:`STAGES` lists these calls, each with the exact function the pipeline calls (the
tiny camlight and tendon_armature are folded into their neighbours).

Method: a batch of real states is taken after a short closed-loop rollout of the config
(``warmup_s``; the controller and harness as configured). The pipeline is replayed on it
once, which gives each stage's own input state ``d_i``. Stage i is then timed as
``jit(vmap(scan over n_steps of: out = stage_i(m, d_i + eps_k); acc += sum(out)))``: the
leaves the stage reads (found from its jaxpr) are shifted by a per-step ``eps_k`` (an input
array, so XLA cannot hoist the stage out of the loop), and the leaves it writes are summed
into the carry (so nothing is dead code). The same harness times the whole ``mjx.step``,
the step with contacts disabled (``opt.disableflags |= CONTACT``), with every constraint
disabled (``CONSTRAINT``) -- both also with sensors off, as MJX's touch sensor needs
contacts, so the step with sensors off is timed as their reference --, a 1-DoF pendulum built in code (the pipeline's floor) and the
harness alone (``stage = identity``, the loop's own cost). Each stage in isolation loses
the fusion with its neighbours that the full step has, so the sum of the stages is
typically above the full step; the shares are of that sum. A stage that writes nothing on
this model (gait2d's only sensors are touch sensors, computed in sensor_acc, so sensor_pos
and sensor_vel are no-ops) times the loop alone (``n_written`` 0).
"""
from __future__ import annotations

import time

import numpy as np

PENDULUM_XML = """<mujoco model="pendulum">
  <option timestep="0.001" integrator="Euler"/>
  <worldbody>
    <body name="link" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" gear="1"/></actuator>
</mujoco>"""


def _stages():
    """[(name, fn(m, d) -> d)] in ``mjx.step`` order (mujoco-mjx internals, impl="jax")."""
    from mujoco.mjx._src import collision_driver, constraint, forward, sensor, smooth, solver
    return [
        ("kinematics", smooth.kinematics),
        ("com", lambda m, d: smooth.camlight(m, smooth.com_pos(m, d))),
        ("tendon", smooth.tendon),
        ("crb", lambda m, d: smooth.tendon_armature(m, smooth.crb(m, d))),
        ("factor_m", smooth.factor_m),
        ("collision", collision_driver.collision),
        ("make_constraint", constraint.make_constraint),
        ("transmission", smooth.transmission),
        ("sensor_pos", sensor.sensor_pos),
        ("velocity", forward.fwd_velocity),
        ("sensor_vel", sensor.sensor_vel),
        ("actuation", forward.fwd_actuation),
        ("acceleration", forward.fwd_acceleration),
        ("solver", _solve),
        ("sensor_acc", sensor.sensor_acc),
        ("euler", forward.euler),
    ]


def _solve(m, d):
    """``forward``'s solver call: solver.solve, or qacc = qacc_smooth without constraint rows."""
    from mujoco.mjx._src import solver
    if d._impl.efc_J.size == 0:
        return d.replace(qacc=d.qacc_smooth)
    return solver.solve(m, d)


STAGES = ("kinematics", "com", "tendon", "crb", "factor_m", "collision", "make_constraint",
          "transmission", "sensor_pos", "velocity", "sensor_vel", "actuation", "acceleration",
          "solver", "sensor_acc", "euler")


def _read_written(fn, m, d):
    """(read, written) leaf indices of ``fn(m, d)`` for one unbatched ``d``: leaves used by
    any equation of its jaxpr, and output leaves that are not the same input passed through."""
    import jax
    from jax.extend.core import Literal
    leaves, tdef = jax.tree_util.tree_flatten(d)

    def f(*ls):
        return jax.tree_util.tree_leaves(fn(m, jax.tree_util.tree_unflatten(tdef, ls)))

    cj = jax.make_jaxpr(f)(*leaves)
    invars = list(cj.jaxpr.invars)
    used = {v for e in cj.jaxpr.eqns for v in e.invars if not isinstance(v, Literal)}
    outs = list(cj.jaxpr.outvars)
    pos = {v: i for i, v in enumerate(invars)}
    used |= {v for j, v in enumerate(outs) if v in pos and pos[v] != j}
    read = [i for i, v in enumerate(invars) if v in used]
    written = [j for j, v in enumerate(outs) if not (v in pos and pos[v] == j)]
    return read, written


def _timer(fn, m, d0, n_steps: int, reps: int, batch: int) -> dict:
    """Wall time per physics step of ``fn(m, d)`` on the batched state ``d0`` (see module doc)."""
    import jax
    import jax.numpy as jnp
    one = jax.tree_util.tree_map(lambda x: x[0], d0)
    read, written = _read_written(fn, m, one)
    flo = lambda x: jnp.issubdtype(x.dtype, jnp.floating)     # noqa: E731

    def run_one(d, eps):
        leaves, tdef = jax.tree_util.tree_flatten(d)

        def body(acc, e):
            ls = [x + e.astype(x.dtype) if (i in read and flo(x)) else x for i, x in enumerate(leaves)]
            out = jax.tree_util.tree_leaves(fn(m, jax.tree_util.tree_unflatten(tdef, ls)))
            s = sum((jnp.sum(out[j].astype(jnp.float32)) for j in written if flo(out[j])), jnp.float32(0))
            return acc + s, None

        acc, _ = jax.lax.scan(body, jnp.float32(0), eps)
        return acc

    f = jax.jit(jax.vmap(run_one, in_axes=(0, None)))
    eps = jnp.full((n_steps,), 1e-9, jnp.float32)
    t0 = time.perf_counter()
    jax.block_until_ready(f(d0, eps))
    first = time.perf_counter() - t0
    ts = []
    for r in range(reps):
        e = eps * (r + 2)
        t0 = time.perf_counter()
        out = jax.block_until_ready(f(d0, e))
        ts.append(time.perf_counter() - t0)
    t = float(np.median(ts))
    return {"wall_s": t, "compile_s": max(0.0, first - t), "us_per_step": 1e6 * t / n_steps,
            "env_steps_s": batch * n_steps / t, "n_read": len(read), "n_written": len(written),
            "finite": bool(np.all(np.isfinite(np.asarray(out))))}


def _remake(m, d):
    """The state ``d`` (qpos, qvel, act, ctrl, applied forces) on another model ``m`` of the
    same bodies (other disable flags: other constraint sizes), after ``mjx.forward``."""
    from mujoco import mjx
    dd = mjx.make_data(m)
    dd = dd.replace(qpos=d.qpos, qvel=d.qvel, act=d.act, ctrl=d.ctrl,
                    xfrc_applied=d.xfrc_applied, qfrc_applied=d.qfrc_applied)
    return mjx.forward(m, dd)


def _model_with_flags(mj_model, flags: int):
    import copy

    from mujoco import mjx
    m2 = copy.copy(mj_model)
    m2.opt.disableflags = int(m2.opt.disableflags) | int(flags)
    return mjx.put_model(m2, impl="jax")


def warm_states(ex, batch: int, warmup_s: float, controller: bool = True):
    """(batch,) mjx.Data after ``warmup_s`` of the config's closed-loop rollout (candidates
    around the initial parameters), with the harness force of its last step applied.
    ``controller=False``: physics only at a constant excitation of 0.1 (cheaper to compile)."""
    import jax
    import jax.numpy as jnp

    from mjxgait.body import sim
    from mjxgait.body.harness import apply_harness
    from mjxgait.benchmarks.common import thetas
    cfg = ex.sim_cfg
    n_rec = max(1, int(round(warmup_s / cfg.record_dt)))
    P = ex.expand(jnp.asarray(thetas(ex, batch)))

    if not controller:
        from mujoco import mjx
        d00 = sim.initial_data(ex.gm, cfg)
        ids = jnp.asarray(ex.gm.muscle_actuator_ids)
        n = int(round(warmup_s / ex.gm.timestep))

        def phys(u):
            d = d00.replace(ctrl=d00.ctrl.at[ids].set(u))
            d = jax.lax.fori_loop(0, n, lambda _, d: mjx.step(ex.gm.mjx_model,
                                                               apply_harness(ex.gm, cfg.harness, d)), d)
            return apply_harness(ex.gm, cfg.harness, d)

        return jax.block_until_ready(jax.jit(jax.vmap(phys))(jnp.linspace(0.05, 0.15, batch)))

    def one(p):
        c = sim.rollout_start(ex.gm, ex.ctrl, cfg, p)
        c, _ = sim.rollout_advance(ex.gm, ex.ctrl, cfg, p, c, n_rec)
        return apply_harness(ex.gm, cfg.harness, c.d)

    return jax.block_until_ready(jax.jit(jax.vmap(one))(P))


def profile_stages(ex, batch: int, n_steps: int = 300, reps: int = 2, warmup_s: float = 0.05,
                   controller: bool = True, variants: bool = True, log=print) -> dict:
    """Rows per stage and per variant (see module doc). Shares: each stage's wall over the
    sum of the stages; ``sum_over_full``: that sum over the whole step's wall.
    ``controller``: warm states from the closed-loop rollout (else constant excitation);
    ``variants=False`` skips the three disabled-flag steps (three more compilations)."""
    import jax
    import mujoco
    from mujoco import mjx
    m = ex.gm.mjx_model
    d0 = warm_states(ex, batch, warmup_s, controller)
    inputs, d = [], d0
    step_fns = _stages()
    for name, fn in step_fns:          # each stage's own input state: replay the pipeline once
        inputs.append(d)
        d = jax.jit(jax.vmap(lambda dd, fn=fn: fn(m, dd)))(d)
    rows = []

    def add(kind, name, fn, mm, dd):
        r = _timer(fn, mm, dd, n_steps, reps, batch)
        r.update(kind=kind, name=name, batch=batch, n_steps=n_steps)
        rows.append(r)
        log(f"  {kind:<8} {name:<28} {r['us_per_step']:>10.2f} us/step  {r['env_steps_s']:>12.0f} env-steps/s",
            flush=True)

    for (name, fn), di in zip(step_fns, inputs):
        add("stage", name, fn, m, di)
    add("step", "mjx.step", mjx.step, m, d0)
    D = mujoco.mjtDisableBit
    # MJX's touch sensor fails without contacts (sensor_acc concatenates none), so the two
    # constraint variants also switch sensors off; "sensors off" alone is their reference
    for name, flag in ((("mjx.step, sensors off", D.mjDSBL_SENSOR),
                        ("mjx.step, contacts+sensors off", D.mjDSBL_CONTACT | D.mjDSBL_SENSOR),
                        ("mjx.step, constraints+sensors off", D.mjDSBL_CONSTRAINT | D.mjDSBL_SENSOR))
                       if variants else ()):
        m2 = _model_with_flags(ex.gm.mj_model, flag)
        add("step", name, mjx.step, m2, jax.jit(jax.vmap(lambda dd, m2=m2: _remake(m2, dd)))(d0))
    pm = mujoco.MjModel.from_xml_string(PENDULUM_XML)
    pmx = mjx.put_model(pm, impl="jax")
    import jax.numpy as jnp
    q = jnp.linspace(0.1, 0.5, batch)[:, None]
    pd = jax.jit(jax.vmap(lambda qq: mjx.forward(pmx, mjx.make_data(pmx).replace(qpos=qq))))(q)
    add("floor", "pendulum mjx.step (1 DoF)", mjx.step, pmx, pd)
    add("floor", "loop harness (identity)", lambda mm, dd: dd.replace(time=dd.time + 1e-3), m, d0)
    stage_sum = sum(r["wall_s"] for r in rows if r["kind"] == "stage")
    full = next(r for r in rows if r["name"] == "mjx.step")
    log(f"  (compile total {sum(r['compile_s'] for r in rows):.1f} s)")
    for r in rows:
        r["share_of_stage_sum"] = r["wall_s"] / stage_sum if r["kind"] == "stage" else None
        r["ratio_to_step"] = r["wall_s"] / full["wall_s"]
    cons = [r for r in rows if r["name"] in ("collision", "make_constraint", "solver")]
    return {"batch": batch, "n_steps": n_steps, "warmup_s": warmup_s, "rows": rows,
            "stage_sum_wall_s": stage_sum, "step_wall_s": full["wall_s"],
            "sum_over_full": stage_sum / full["wall_s"],
            "constraint_pipeline_share": sum(r["share_of_stage_sum"] for r in cons),
            "method": "stage(d_i + eps_k) scanned over n_steps, vmapped; read leaves shifted, "
                      "written leaves summed; d_i from one replay of the pipeline on states "
                      "after warmup_s of the closed-loop rollout"}


def print_table(prof: dict, log=print) -> None:
    log(f"per-stage profile of mjx.step, batch {prof['batch']}, {prof['n_steps']} steps:")
    log(f"  {'kind':<8} {'name':<28} {'us/step':>10} {'share':>7} {'x step':>7}")
    for r in prof["rows"]:
        sh = f"{100 * r['share_of_stage_sum']:6.1f}%" if r["share_of_stage_sum"] is not None else "      -"
        log(f"  {r['kind']:<8} {r['name']:<28} {r['us_per_step']:>10.2f} {sh:>7} {r['ratio_to_step']:>7.2f}")
    log(f"  sum of stages / full step = {prof['sum_over_full']:.2f}; collision + make_constraint + "
        f"solver = {100 * prof['constraint_pipeline_share']:.1f} % of the stage sum", flush=True)
