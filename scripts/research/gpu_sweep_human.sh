# One GPU call: harness-free human-walk sweeps (issue 12), several configs side by side on
# one GPU (each process gets GPU_MEM_FRACTION of the memory; their compiles overlap on the
# host cores). Usage on the device machine:
#   bash scripts/research/gpu_sweep_human.sh OUTDIR SECONDS CONFIG[,CONFIG...] [--set k=v ...]
# Each sweep ends normally once optimizer.max_wall_s passes (set it with --set, below
# SECONDS minus compile and the final evaluation); SECONDS is the hard timeout. Copies back
# best_params.json, checkpoint.npz (holds the history; resume with --resume after writing
# the run's config.toml) and the best candidate's summary.json to OUTDIR/CONFIG/, and the
# log to OUTDIR/CONFIG.log (the device tool returns at most 8 files per call).
set -u
out=$1; secs=$2; cfgs=$3; shift 3
source scripts/research/gpu_setup.sh || exit 1
export XLA_PYTHON_CLIENT_MEM_FRACTION=${GPU_MEM_FRACTION:-0.45}
mkdir -p /tmp/runs
for cfg in ${cfgs//,/ }; do
  mkdir -p "$out/$cfg"
  ( timeout -s INT -k 60 "$secs" python3 -m mjxgait.sweep "$cfg" --out "/tmp/runs/$cfg" --no-video "$@" \
      2>&1 | grep -v -i warp | tr '\r' '\n' | grep -v "it/s\]$" > "$out/$cfg.log"
    run=/tmp/runs/$cfg
    for f in best_params.json checkpoint.npz; do [ -f "$run/$f" ] && cp "$run/$f" "$out/$cfg/"; done
    [ -f "$run/best/summary.json" ] && cp "$run/best/summary.json" "$out/$cfg/best_summary.json" ) &
done
wait
tail -n 8 "$out"/*.log
