"""``python -m mjxgait.bench [--batch N,N,...] [--steps N] [--json FILE] [--config C] [--set k=v] [--devices N]``

Throughput of the full step (controller + gait2d MJX model + sensors + recording) per batch
size: env-steps/s (physics steps x candidates per wall second), simulated seconds per wall
second, compile time and peak device memory; in the same run the MuJoCo C baseline on all
CPU cores (``mujoco.rollout``, same model and solver settings, the open-loop controller's
excitation precomputed, so the C number excludes any closed-loop controller cost: a
generous baseline), and the closed-loop C peer (``c_closed_loop``: MuJoCo C physics per
control tick + the same JAX controller on the CPU backend, :mod:`mjxgait.benchmarks.c_peer`).
``--profile-stages`` times each stage of ``mjx.step`` (:mod:`mjxgait.benchmarks.stages`).
``--guard N`` adds the accuracy guard (:mod:`mjxgait.benchmarks.guard`): N parameter vectors
simulated under the configured (fast) settings and under a fine reference (0.5 ms, 50
solver iterations, the config's own control tick), comparing distance, fall flag and
cross-correlation; ``--model`` picks the model (e.g. gait2d_walk). ``--devices N`` (N > 1)
also runs every batch sharded over N local devices (``jax.shard_map``, population axis split,
as the optimiser does) and reports the strong-scaling efficiency at the same total batch,
``throughput(N devices) / (N * throughput(1 device))``; on a CPU host N virtual devices are
created (``--xla_force_host_platform_device_count``), which share the same cores, so there it
only checks the plumbing.
"""
from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

from mjxgait.cli.common import run_main, setup_jax_env
from mjxgait.cli.console import make_parser

#: The overrides of the embedded default config (the benchmark kernels' ``DEFAULT_SET``; a
#: test keeps them equal), here so that ``--help`` needs no jax.
DEFAULT_SET = ["controller.arch=muscle8", "harness.enabled=true"]


def _parser():
    ap = make_parser("bench", __doc__)
    ap.add_argument("--batch", default="1,16,64", help="comma-separated batch sizes")
    ap.add_argument("--steps", type=int, default=1000, help="physics steps per rollout")
    ap.add_argument("--json", type=Path, default=None, help="write results as JSON here")
    ap.add_argument("--config", default=None, help="config name/path (default: embedded default)")
    ap.add_argument("--set", dest="overrides", action="append", default=None, metavar="KEY=VALUE",
                    help=f"config overrides (default without --config: {' '.join(DEFAULT_SET)})")
    ap.add_argument("--c-batch", type=int, default=0, help="MuJoCo C baseline batch (0 = largest --batch, max 4096)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the MuJoCo C baselines")
    ap.add_argument("--guard", type=int, default=0, help="accuracy guard on N parameter vectors")
    ap.add_argument("--guard-duration", type=float, default=2.0, help="simulated seconds of each guard rollout")
    ap.add_argument("--guard-fine-timestep", type=float, default=0.0005,
                    help="physics step of the guard's fine reference [s] (default 0.5 ms)")
    ap.add_argument("--guard-ref", choices=("config", "fast"), default="config",
                    help="control tick of the guard's reference: the config's own (default) or the fast run's")
    ap.add_argument("--model", default=None, help="model name or path, e.g. gait2d_walk (= --set model=...)")
    ap.add_argument("--c-closed-batch", type=int, default=0,
                    help="closed-loop MuJoCo C peer batch (0 = as --c-batch; -1 = skip it)")
    ap.add_argument("--c-closed-duration", type=float, default=0.0,
                    help="simulated seconds of the closed-loop C peer (0 = min(duration, 1 s))")
    ap.add_argument("--profile-stages", action="store_true",
                    help="per-stage profile of mjx.step (kinematics ... Euler), contacts/constraints "
                         "off and a 1-DoF pendulum, at --stage-batch")
    ap.add_argument("--stage-batch", type=int, default=0, help="batch of --profile-stages (0 = largest --batch)")
    ap.add_argument("--stage-steps", type=int, default=300, help="scanned steps per stage timing")
    ap.add_argument("--skip-mjx", action="store_true",
                    help="skip the MJX throughput rows (e.g. a guard-only call; implies --no-baseline)")
    ap.add_argument("--reps", type=int, default=3, help="timed calls per row after the first (the median is reported)")
    ap.add_argument("--against", action="append", default=None, metavar="KEY=VALUE",
                    help="also time the config with these extra overrides (repeatable), alternating "
                         "rep by rep with the plain config at the largest --batch, e.g. "
                         "--against muscle.model='\"compliant\"'")
    ap.add_argument("--profile", action="store_true",
                    help="also time physics alone, + harness, + sensors/controller at the largest batch")
    ap.add_argument("--devices", type=int, default=1, metavar="N",
                    help="also run each batch sharded over N local devices and report the scaling "
                         "efficiency (on CPU, N virtual devices are created)")
    return ap


def _main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.devices < 1:
        raise SystemExit("error: --devices needs N >= 1")
    setup_jax_env()
    if args.devices > 1 and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        # virtual CPU devices (only affects the host platform; GPUs are counted as they are)
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                                   f" --xla_force_host_platform_device_count={args.devices}").strip()
    import jax
    import mujoco

    from mjxgait.benchmarks.c_peer import bench_c, bench_c_closed_loop
    from mjxgait.benchmarks.common import experiment
    from mjxgait.benchmarks.guard import accuracy_guard
    from mjxgait.benchmarks.kernels import bench_mjx, bench_parts
    from mjxgait.core._mjx import mjx  # noqa: F401  (quietly: stdout carries the JSON lines)

    # the bench default (8-CPG network + harness) applies only to the embedded default config
    overrides = (DEFAULT_SET if args.config is None else []) if args.overrides is None else args.overrides
    batches = [int(b) for b in args.batch.split(",") if b.strip()]
    if not batches or min(batches) < 1 or args.steps < 1:
        raise SystemExit("error: --batch needs positive integers and --steps >= 1")
    if args.model:
        overrides = list(overrides) + [f'model="{args.model}"']
    probe = experiment(args.config, overrides, 1.0)
    rec = probe.sim_cfg.record_dt
    duration = max(rec, round(args.steps * probe.gm.timestep / rec) * rec)
    ex = experiment(args.config, overrides, duration)
    m = ex.gm.mj_model
    import importlib.metadata as md
    info = {"device": str(jax.devices()[0]), "device_kind": jax.devices()[0].device_kind,
            "platform": jax.default_backend(), "cpu_count": os.cpu_count(), "host": platform.node(),
            "jax": jax.__version__, "mujoco": mujoco.__version__, "mujoco_mjx": md.version("mujoco-mjx"),
            "arch": ex.cfg.controller.arch, "n_params": ex.spec.n_all, "overrides": overrides,
            "timestep": m.opt.timestep, "iterations": int(m.opt.iterations),
            "ls_iterations": int(m.opt.ls_iterations), "integrator": int(m.opt.integrator),
            "control_dt": ex.sim_cfg.control_dt, "record_dt": rec, "duration_s": duration,
            "physics_steps": int(round(duration / m.opt.timestep)), "harness": ex.sim_cfg.harness.enabled,
            "unroll": ex.sim_cfg.unroll, "chunk": ex.cfg.sim.chunk,
            "xla_flags": os.environ.get("XLA_FLAGS", "")}
    print(json.dumps(info), flush=True)
    rows = []
    print(f"{'batch':>7} {'compile_s':>9} {'wall_s':>8} {'env-steps/s':>12} {'sim-s/s':>9} {'peak MB':>8}")
    for b in ([] if args.skip_mjx else batches):
        r = bench_mjx(ex, b, args.reps)
        rows.append(r)
        pk = f"{r['peak_bytes'] / 2**20:.0f}" if r["peak_bytes"] else "-"
        print(f"{b:>7} {r['compile_s']:>9.1f} {r['wall_s']:>8.3f} {r['env_steps_s']:>12.0f} "
              f"{r['sim_s_per_s']:>9.1f} {pk:>8}", flush=True)
    result = {"info": info, "mjx": rows}
    if args.skip_mjx:
        args.no_baseline, args.profile = True, False
    if args.profile:
        full = max(rows, key=lambda r: r["batch"])
        parts = bench_parts(ex, full["batch"], max(1, min(args.reps, 2)))
        parts.append({"part": "full rollout (+ recording, fall detection)", **{k: full[k] for k in
                      ("batch", "wall_s", "env_steps_s", "sim_s_per_s")}})
        for r in parts:
            r["share_of_full"] = r["wall_s"] / full["wall_s"]
            print(f"  {r['part']:<45} {r['env_steps_s']:>12.0f} env-steps/s  {100 * r['share_of_full']:5.1f} % of full",
                  flush=True)
        result["profile"] = parts
    if args.profile_stages:
        from mjxgait.benchmarks.stages import print_table, profile_stages
        sb = args.stage_batch or max(batches)
        prof = profile_stages(ex, sb, n_steps=args.stage_steps, reps=max(1, min(args.reps, 2)))
        print_table(prof)
        result["profile_stages"] = prof
    if args.devices > 1:
        n = args.devices
        print(f"sharded over {n} devices ({[str(d) for d in jax.local_devices()[:n]]}):")
        print(f"{'batch':>7} {'compile_s':>9} {'wall_s':>8} {'env-steps/s':>12} {'sim-s/s':>9} {'efficiency':>10}")
        srows = []
        for r1 in rows:
            rn = bench_mjx(ex, r1["batch"], args.reps, devices=n)
            rn["scaling_efficiency"] = rn["env_steps_s"] / (n * r1["env_steps_s"])
            srows.append(rn)
            print(f"{rn['batch']:>7} {rn['compile_s']:>9.1f} {rn['wall_s']:>8.3f} {rn['env_steps_s']:>12.0f} "
                  f"{rn['sim_s_per_s']:>9.1f} {rn['scaling_efficiency']:>10.2f}", flush=True)
        result["sharded"] = {"devices": n, "rows": srows,
                             "definition": "env_steps_s(N devices) / (N * env_steps_s(1 device)), same total batch"}
    if not args.no_baseline:
        cb = args.c_batch or min(max(batches), 4096)
        c = bench_c(ex, cb, os.cpu_count() or 1)
        result["mujoco_c"] = c
        best = max(rows, key=lambda r: r["sim_s_per_s"])
        result["ratio_best_mjx_over_c"] = best["sim_s_per_s"] / c["sim_s_per_s"]
        print(f"MuJoCo C ({c['threads']} threads, batch {cb}, open-loop): {c['env_steps_s']:.0f} env-steps/s, "
              f"{c['sim_s_per_s']:.1f} sim-s/s; best MJX / C = {result['ratio_best_mjx_over_c']:.2f}", flush=True)
        if args.c_closed_batch >= 0:
            ccb = args.c_closed_batch or cb
            cdur = args.c_closed_duration or min(duration, 1.0)
            cc = bench_c_closed_loop(ex, ccb, os.cpu_count() or 1, cdur)
            result["c_closed_loop"] = cc
            result["ratio_best_mjx_over_c_closed"] = best["sim_s_per_s"] / cc["sim_s_per_s"]
            print(f"MuJoCo C closed loop ({cc['threads']} threads, batch {ccb}, {cc['duration_s']:.2f} s, "
                  f"controller {100 * cc['controller_share']:.0f} % of wall): {cc['env_steps_s']:.0f} env-steps/s, "
                  f"{cc['sim_s_per_s']:.1f} sim-s/s; best MJX / C closed = "
                  f"{result['ratio_best_mjx_over_c_closed']:.2f}", flush=True)
    if args.against:
        from mjxgait.benchmarks.kernels import bench_against
        ex_b = experiment(args.config, list(overrides) + list(args.against), duration)
        ab = bench_against(ex, ex_b, max(batches), args.reps)
        ab["against"] = list(args.against)
        result["against"] = ab
        print(f"against {' '.join(args.against)} (batch {ab['batch']}, alternating, {ab['reps']} reps): "
              f"{ab['a']['sim_s_per_s']:.1f} -> {ab['b']['sim_s_per_s']:.1f} sim-s/s, "
              f"ratio {ab['ratio_b_over_a']:.3f}", flush=True)
    if args.guard:
        g = accuracy_guard(args.config, overrides, args.guard_duration, args.guard,
                           args.guard_fine_timestep, ref_control=args.guard_ref)
        result["accuracy_guard"] = g
        print("accuracy guard:", json.dumps(g), flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
