#!/usr/bin/env bash
# The small-batch latency levers of the faster-step issue (item 3), one device call:
# python -m mjxgait.bench on CONFIG at BATCH, each lever against the plain config in the same
# process (--against: alternating rep by rep), one bench process per lever, stopping before a
# lever that would pass BUDGET_S (each takes about 2 compiles; the plain config's compile is
# reused from the call's compile cache after the first).
#
#   bash scripts/research/gpu/latency.sh OUTDIR BUDGET_S CONFIG BATCH LEVER [LEVER ...]
#   e.g. bash scripts/research/gpu/latency.sh "$OUT" 520 human_walk 512 sim.unroll=2 sim.unroll=4
#
# On the device machine from the repo root, with carry [".wheels"]. A LEVER is one --set
# (KEY=VALUE). Files: one LEVER-named JSON per lever (bench's --json), call.log.
# GPU_SETUP=none skips the wheels (a CPU dry run; PYTHON=.venv/bin/python).
set -u
out=$1; budget=$2; cfg=$3; batch=$4; shift 4
py=${PYTHON:-python3}
exec > >(tee "$out/call.log") 2>&1
t0=$SECONDS
if [ "${GPU_SETUP:-}" != "none" ]; then source scripts/research/gpu_setup.sh || exit 1; fi
export PYTHONUNBUFFERED=1 MUJOCO_GL=disable
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jax_cache}
per=${LEVER_S:-150}
for lever in "$@"; do
  left=$((budget - (SECONDS - t0)))
  if [ "$left" -lt "$per" ]; then echo "skipped $lever: $left s left (< $per s)"; continue; fi
  name=$(echo "$lever" | tr -c 'A-Za-z0-9_.=\n' '_' | tr '=' '_')
  echo "== $lever at batch $batch ($left s left)"
  timeout "$left" $py -m mjxgait.bench --config "$cfg" --batch "$batch" --steps ${BENCH_STEPS:-2000} \
    --no-baseline --reps ${REPS:-5} --against "$lever" --json "$out/$name.json" 2>&1 | grep -v -i warp | tail -n 8
done
echo "call done at $((SECONDS - t0)) s"
