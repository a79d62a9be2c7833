# One GPU call: throughput table + C baseline, scoring cost, accuracy guard (each bounded).
# Usage on the device machine: bash scripts/gpu_bench_all.sh OUTDIR
set -u
out=${1:-/tmp/out}
source scripts/gpu_setup.sh || exit 1
timeout 300 python3 -m mjxgait.bench --batch 2048,16384 --steps 1000 --reps 2 --c-batch 2048 \
  --json $out/bench_gpu.json 2>&1 | grep -v -i warp | tee $out/bench.log
timeout 100 python3 scripts/bench_score.py --batch 4096 --rollout-batch 2048 2>&1 | grep -v -i warp | tee $out/score.json
timeout 200 python3 -m mjxgait.bench --batch 64 --steps 100 --reps 1 --no-baseline --guard 32 \
  --guard-duration 2.0 --json $out/guard_gpu.json 2>&1 | grep -v -i warp | tee $out/guard.log
