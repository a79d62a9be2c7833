# GPU benchmark calls (issue 6). Usage on the device machine:
#   bash scripts/research/gpu_bench_all.sh OUTDIR STAGE      (STAGE = 1 or 2; each fits one 600-s call)
# Every stage writes JSON per measurement into OUTDIR and logs to OUTDIR/bench_STAGE.log.
set -u
out=${1:-/tmp/out}; stage=${2:-1}
source scripts/research/gpu_setup.sh || exit 1
B="python3 -m mjxgait.bench"
CB="FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
log=$out/bench_$stage.log
run() { local t=$1; shift; echo "=== $*" | tee -a $log; timeout $t "$@" 2>&1 | grep -v -i warp | tee -a $log; }
if [ "$stage" = 1 ]; then
  # baseline settings (1 ms Euler, 1/4 iterations), full step with recording, and C on all cores
  run 220 $B --batch 16384,32768,65536 --steps 1000 --reps 2 --c-batch 4096 --json $out/bench_base.json
  # where the time goes at batch 16,384
  run 150 $B --batch 16384 --steps 1000 --reps 2 --no-baseline --profile --json $out/bench_profile.json
  # the same program with the while loops inside CUDA graphs (command buffers)
  XLA_FLAGS="--xla_gpu_enable_command_buffer=$CB" run 80 $B --batch 16384 --steps 1000 --reps 2 \
      --no-baseline --json $out/bench_cmdbuf.json
  # physics sub-step loop unrolled (5 steps per control tick)
  run 100 $B --batch 16384 --steps 1000 --reps 2 --no-baseline --set controller.arch=muscle8 \
      --set harness.enabled=true --set sim.unroll=5 --json $out/bench_unroll5.json
else
  # accuracy guard of the baseline settings against the fine reference (0.5 ms, 50 iterations)
  run 150 $B --batch 64 --steps 100 --reps 1 --no-baseline --guard 64 --guard-duration 2.0 \
      --json $out/guard_base.json
  # coarser steps: 2 ms physics, 10 ms control tick (fails the guard on CPU; measured for the record)
  S="--set controller.arch=muscle8 --set harness.enabled=true --set sim.timestep=0.002 --set sim.control_dt=0.01"
  run 150 $B --batch 16384 --steps 500 --reps 2 --no-baseline $S --guard 64 --guard-duration 2.0 \
      --json $out/bench_ts2.json
  # a 10-s rollout of 16,384 candidates at the baseline settings, and its peak memory
  run 150 $B --batch 16384 --steps 10000 --reps 2 --no-baseline --json $out/bench_10s.json
  run 60 python3 scripts/research/bench_score.py --batch 4096 --rollout-batch 2048
fi
