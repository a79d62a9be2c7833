# One GPU call: the muscle8_walk research sweep (issue 5). Usage on the device machine:
#   bash scripts/research/gpu_sweep_walk.sh OUTDIR [extra --set overrides...]
# Writes OUTDIR/muscle8_walk_gpu/ (history.csv and checkpoint.npz survive a timeout; resume
# with python -m mjxgait.sweep --resume DIR, also on a CPU).
set -u
out=${1:-/tmp/out}; shift || true
source scripts/research/gpu_setup.sh || exit 1
timeout ${SWEEP_TIMEOUT:-540} python3 -m mjxgait.sweep muscle8_walk --out $out/muscle8_walk_gpu --no-video "$@" \
  2>&1 | grep -v -i warp | tee $out/sweep.log
