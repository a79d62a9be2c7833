# One GPU call: the gradient study of issue 16 (scripts/research/gradient_study.py) on the device,
# writing OUTDIR/gpu.json (every raw number; finished cells are kept if the call is cut off:
# the JSON is rewritten after each cell) and OUTDIR/gpu.log. Usage on the device machine:
#   bash scripts/research/gpu_gradient_study.sh OUTDIR [SECONDS]
# Environment: CELLS=name,name (default: all cells, in the order of all_cells()),
# STUDY_ARGS="--seeds 10 --K 8 --steps 4 --ref-pairs 200" (passed through),
# SMOKE=1: the tiny --smoke cells (a CPU check of this script:
#   SMOKE=1 GPU_SETUP=none bash scripts/research/gpu_gradient_study.sh /tmp/out).
# GPU_SETUP=none skips scripts/research/gpu_setup.sh (the wheels in .whl/; use the local venv).
# Then, anywhere: python scripts/research/gradient_table.py cpu.json OUTDIR/gpu.json > table.md
set -u
out=$1; secs=${2:-540}
mkdir -p "$out"
if [ "${GPU_SETUP:-gpu}" != "none" ]; then
  source scripts/research/gpu_setup.sh || exit 1
  export XLA_PYTHON_CLIENT_MEM_FRACTION=${GPU_MEM_FRACTION:-0.9}
else
  export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
args=(--out "$out/gpu.json")
[ -n "${CELLS:-}" ] && args+=(--cells "$CELLS")
if [ "${SMOKE:-0}" = "1" ]; then
  args+=(--smoke)
else
  # shellcheck disable=SC2206
  args+=(${STUDY_ARGS:---seeds 10 --K 8 --steps 4 --ref-pairs 200})
fi
export GRADIENT_STUDY_CACHE=${GRADIENT_STUDY_CACHE:-/tmp/gradient_study_cache}
timeout -s INT -k 30 "$secs" python3 scripts/research/gradient_study.py "${args[@]}" 2>&1 \
  | grep --line-buffered -v -i warp | tee "$out/gpu.log" | grep -E "^\[gradient_study\]|FAILED|cos|gain" | tail -n 60
python3 scripts/research/gradient_table.py "$out/gpu.json" > "$out/gpu_table.md" && tail -n +1 "$out/gpu_table.md" | head -n 80
