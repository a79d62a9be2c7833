#!/usr/bin/env bash
# Issue 33: one GPU call of portfolio searches that chain (python -m mjxgait.portfolio).
#
#   bash scripts/research/gpu/portfolio.sh OUTDIR BUDGET_S CONFIG[,CONFIG...] [--bench CONFIG:BATCH]
#
# On the device machine from the repo root, with carry [".wheels", ".pfcarry"]. Each CONFIG
# runs in its own process (side by side on one GPU: GPU_MEM_FRACTION each, default 0.9 / n)
# for BUDGET_S seconds of search (--budget-s: it ends before the generation that would pass
# it, then verifies and writes). If .pfcarry/CONFIG.tar exists (the folder an earlier call
# returned) the run resumes from it exactly; else it starts. --bench CONFIG:BATCH first runs
# python -m mjxgait.bench at that batch on the same GPU (the utilisation baseline, alone on
# the device). Returns at most 8 files: CONFIG.tar (the run folder: checkpoint, history,
# islands, best parameters, summary) and CONFIG.log per config, bench.json, call.log.
# GPU_SETUP=none skips the wheels (a CPU dry run: JAX_PLATFORMS=cpu, PYTHON=.venv/bin/python);
# PF_ROOT (default /tmp/pf) is where the run folders live during the call.
set -u
out=$1; budget=$2; cfgs=$3; shift 3
bench=""; [ "${1:-}" = "--bench" ] && bench=$2
py=${PYTHON:-python3}
exec > >(tee "$out/call.log") 2>&1
t0=$SECONDS
if [ "${GPU_SETUP:-}" != "none" ]; then source scripts/research/gpu_setup.sh || exit 1; fi
export PYTHONUNBUFFERED=1 MUJOCO_GL=disable
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jax_cache}
n=$(echo "${cfgs//,/ }" | wc -w)
if [ -n "$bench" ]; then
  bc=${bench%%:*}; bb=${bench##*:}
  timeout 240 $py -m mjxgait.bench --config "$bc" --batch "$bb" --steps ${BENCH_STEPS:-2000} --no-baseline \
    --json "$out/bench.json" 2>&1 | grep -v -i warp | tail -n 12
  echo "bench done at $((SECONDS - t0)) s"
fi
export XLA_PYTHON_CLIENT_MEM_FRACTION=${GPU_MEM_FRACTION:-$(python3 -c "print(round(0.9 / $n, 2))")}
root=${PF_ROOT:-/tmp/pf}
mkdir -p "$root"
pids=()
for cfg in ${cfgs//,/ }; do
  (
    run=$root/$cfg
    if [ -f ".pfcarry/$cfg.tar" ]; then
      rm -rf "$run"; tar -C "$root" -xf ".pfcarry/$cfg.tar"
      args=(--resume "$run")
    else
      args=("$cfg" --out "$run" ${PF_SETS:-})
    fi
    timeout -s INT -k 30 $((budget + 240)) $py -m mjxgait.portfolio "${args[@]}" --budget-s "$budget" \
      2>&1 | grep -v -i warp > "$out/$cfg.log"
    tar -C "$root" -cf "$out/$cfg.tar" "$cfg"
  ) &
  pids+=($!)
done
wait "${pids[@]}"     # not a bare wait: that would also wait for the tee of the log, which never ends
for cfg in ${cfgs//,/ }; do echo "== $cfg"; tail -n 4 "$out/$cfg.log"; done
echo "call done at $((SECONDS - t0)) s"
