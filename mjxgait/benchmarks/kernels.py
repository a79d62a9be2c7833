"""Benchmark kernels of ``python -m mjxgait.bench`` (:mod:`mjxgait.cli.bench`): MJX throughput
per batch size (optionally sharded over devices) and per part of the step."""
from __future__ import annotations

import numpy as np

from mjxgait.benchmarks.common import experiment, peak_bytes, thetas, time_fn

DEFAULT_SET = ["controller.arch=muscle8", "harness.enabled=true"]




def _checksummed(ex):
    """``t -> (distance (batch,), checksum (batch,))`` of ``ex.rollout``: the checksum of the
    whole trajectory keeps XLA from dropping the 100-Hz recording."""
    import jax
    import jax.numpy as jnp

    def run(t):
        r = ex.rollout(t)
        rec = sum(jnp.sum(x.astype(jnp.float32).reshape(x.shape[0], -1), -1)
                  for x in jax.tree_util.tree_leaves((r.traj, r.aux, r.qpos)))
        return r.metrics.distance_m, rec
    return run


def bench_mjx(ex, batch: int, reps: int = 3, devices: int = 1) -> dict:
    """One batch size; ``devices > 1``: the batch split over that many local devices."""
    import jax
    import jax.numpy as jnp
    th = jnp.asarray(thetas(ex, batch))
    run = _checksummed(ex)
    f = jax.jit(run)
    if devices > 1:  # noqa: SIM108
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        from mjxgait.core.batching import check_divisible
        local = jax.local_devices()
        if devices > len(local):
            raise SystemExit(f"error: --devices {devices} but only {len(local)} local device(s); on CPU "
                             f"start with XLA_FLAGS=--xla_force_host_platform_device_count={devices} "
                             f"(jax may already be initialised when the flag is added here)")
        try:
            check_divisible(batch, devices, "batch")
        except ValueError as e:
            raise SystemExit(f"error: {e} (--devices {devices})") from None
        mesh = Mesh(np.array(local[:devices]), ("pop",))
        f = jax.jit(jax.shard_map(run, mesh=mesh,
                                  in_specs=PartitionSpec("pop"), out_specs=(PartitionSpec("pop"), PartitionSpec("pop")),
                                  check_vma=False))
        th = jax.device_put(th, NamedSharding(mesh, PartitionSpec("pop")))
    first, t = time_fn(f, th, reps)
    compile_s = first
    n_steps = int(round(ex.sim_cfg.duration_s / ex.gm.timestep))
    return {"batch": batch, "devices": devices, "wall_s": t, "compile_s": compile_s - t,
            "env_steps_s": batch * n_steps / t, "sim_s_per_s": batch * ex.sim_cfg.duration_s / t,
            "peak_bytes": peak_bytes()}


def bench_against(ex_a, ex_b, batch: int, reps: int = 3) -> dict:
    """The same batch under two experiments (``ex_b``: ``ex_a`` with other settings, e.g.
    compliant muscles), compiled first and then timed alternately rep by rep so that a
    machine whose speed drifts (a shared CPU) slows both alike: median walls, sim-s/s and
    the ratio b / a of the simulated seconds per wall second."""
    import jax
    import jax.numpy as jnp
    import time
    th = jnp.asarray(thetas(ex_a, batch))
    fs = [jax.jit(_checksummed(ex)) for ex in (ex_a, ex_b)]
    compile_s, walls = [], [[], []]
    for f in fs:
        t0 = time.perf_counter()
        jax.block_until_ready(f(th))
        compile_s.append(time.perf_counter() - t0)
    for r in range(reps):
        for i, f in enumerate(fs):
            t0 = time.perf_counter()
            jax.block_until_ready(f(th + 1e-6 * (r + 1)))
            walls[i].append(time.perf_counter() - t0)
    out = {"batch": batch, "reps": reps}
    for key, ex, w, c in zip(("a", "b"), (ex_a, ex_b), walls, compile_s):
        t = float(np.median(w))
        out[key] = {"wall_s": t, "compile_s": c, "sim_s_per_s": batch * ex.sim_cfg.duration_s / t,
                    "walls_s": [float(x) for x in w]}
    out["ratio_b_over_a"] = out["b"]["sim_s_per_s"] / out["a"]["sim_s_per_s"]
    return out


def bench_parts(ex, batch: int, reps: int = 2) -> list[dict]:
    """Where the time goes: the same number of physics steps for ``batch`` candidates with
    (a) ``mjx.step`` alone at constant excitation, (b) + the harness force, (c) + sensors
    and the controller at each control tick (no recording, no fall detection), against the
    full rollout of :func:`bench_mjx`. Each row: env-steps/s and share of the full step time."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from mjxgait.body import model as mdl
    from mjxgait.body.harness import apply_harness
    from mjxgait.body.sim import initial_data
    gm, cfg, ctrl = ex.gm, ex.sim_cfg, ex.ctrl
    n_rec, n_ticks, n_sub = cfg.counts(gm.timestep)
    n_steps = n_rec * n_ticks * n_sub
    m = gm.mjx_model
    d0 = initial_data(gm, cfg)
    ctrl_idx = jnp.asarray(gm.muscle_actuator_ids)
    P = ex.expand(jnp.asarray(thetas(ex, batch)))

    def physics_only(p, harness):
        d = d0.replace(ctrl=d0.ctrl.at[ctrl_idx].set(0.1 + 0.0 * p[0]))
        def body(_, d):
            d = apply_harness(gm, cfg.harness, d) if harness else d
            return mjx.step(m, d)
        d = jax.lax.fori_loop(0, n_steps, body, d)
        return jnp.sum(d.qpos)

    def with_controller(p):
        cs = ctrl.init(p)
        def tick(c, k):
            d, s, cs = c
            cs, u, _ = ctrl.step(p, cs, s, k * cfg.control_dt)
            d = d.replace(ctrl=d.ctrl.at[ctrl_idx].set(jnp.clip(u, 0.0, 1.0)))
            d = jax.lax.fori_loop(0, n_sub, lambda _, d: mjx.step(m, apply_harness(gm, cfg.harness, d)), d)
            return (d, mdl.sensors(gm, d), cs), None
        (d, _, _), _ = jax.lax.scan(tick, (d0, mdl.sensors(gm, d0), cs), jnp.arange(n_rec * n_ticks))
        return jnp.sum(d.qpos)

    rows = []
    for name, fn in (("mjx.step only", lambda p: physics_only(p, False)),
                     ("+ harness", lambda p: physics_only(p, True)),
                     ("+ sensors + controller", with_controller)):
        _, t = time_fn(jax.jit(jax.vmap(fn)), P, reps)
        rows.append({"part": name, "batch": batch, "wall_s": t, "env_steps_s": batch * n_steps / t,
                     "sim_s_per_s": batch * cfg.duration_s / t})
    return rows
