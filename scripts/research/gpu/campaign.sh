#!/usr/bin/env bash
# The GPU campaign of issue 26: the pending GPU measurements in parts 1 and 3 (part 2 has
# moved to scripts/research/gpu/portfolio.sh), one device call each (<= 540 s of the 600-s
# limit, wheel install and compiles included; <= 8 files each).
#
#   bash scripts/research/gpu/campaign.sh PART OUTDIR [--dry-run]        PART = 1, 2 or 3
#
# On the device machine, from the repo root, with carry [".wheels"] (scripts/research/gpu_setup.sh
# installs them; the image has jax 0.11.2 and Python 3.12). The device command line:
#   bash scripts/research/gpu/campaign.sh 1 "$OUT"
# (likewise 3; environment settings below go in front, e.g. ONLY=stages_human_walk bash ...).
#
#   Part 1  profile and guard, in order of importance, each step's timeout budgeted from its
#           costs: 45 s of compile per distinct batch size per program (about 44 s measured
#           on the H200; CAMPAIGN_COMPILE_S), plus estimates of the start-up (~20 s), the
#           timed rollouts (~10 s) and the C peers (~35 s):
#           1. bench_human_walk: python -m mjxgait.bench on human_walk at 4,096 / 16,384 with
#              the open-loop C peer (4,096 x 1 s) and the closed-loop C peer (1,024 x 0.2 s)
#              on all host cores (155 s);
#           2. guard_1ms, guard_2ms: the accuracy guard of human_walk at 1 ms and at 2 ms
#              (2-ms control tick), side by side (no timing is reported from them; 130 s);
#           3. bench_default: the bench default (muscle8 + harness) at 16,384 with both C
#              peers (110 s);
#           4. stages_human_walk: --profile-stages of human_walk at 16,384 (about 40
#              programs: an estimated ~300 s), started only with >= 240 s left, so a full
#              part-1 call most likely records it as skipped; it gets its own call:
#              ONLY=stages_human_walk bash scripts/research/gpu/campaign.sh 1 "$OUT".
#           Files: bench_human_walk.json, guard_human_walk_1ms.json,
#           guard_human_walk_2ms.json, bench_default.json, stages_human_walk.json (the last
#           only when that step runs).
#           Why: on a real H200 every step of the earlier part 1 timed out: each batch's
#           compile took about 44 s, so bench_human_walk (4,096 / 16,384 / 65,536, then the
#           closed-loop C peer at 4,096 x 0.5 s) did not finish within its 175-s timeout.
#   Part 2  moved: the time to a human-like gait is measured by the portfolio runbook,
#           scripts/research/gpu/portfolio.sh (issue 33). Part 2 prints that pointer and
#           exits 0 (no setup, no GPU work); campaign_2.json records one step, time_to_gait,
#           with status "moved". Files: campaign_2.json, part2.log.
#   Part 3  the gradient study cells that never ran (scripts/research/gradient_study.py):
#           human_walk_cpg@1s, @2s, @5s and single_joint@2s, the two configs side by side
#           (P3_PARALLEL=1: their compiles overlap on the host cores; wall times then share
#           the GPU), and their table (scripts/research/gradient_table.py, as docs/gradients.md).
#           Files: gradient_cpg.json, gradient_single_joint.json, gradient_table.md.
#
# Every step runs under `timeout`, capped by the part's deadline (CAMPAIGN_BUDGET_S, default
# 540 s from the script's start, setup included); a failed or timed-out step is recorded
# and the next one runs; a step with NEED_S (not scaled) is skipped, not started, when less
# than that is left. OUTDIR/campaign_PART.json lists each step's status, rc, seconds and
# files (rewritten after every step); OUTDIR/partPART.log holds the output.
# --dry-run: the same steps and files at tiny sizes on the CPU (no wheel install; Python
# from .venv when present; JAX_PLATFORMS=cpu): the check that this script works.
#
# Environment: ONLY=step,step (run only these steps; names in campaign_PART.json),
# CAMPAIGN_BUDGET_S, CAMPAIGN_TIMEOUT_SCALE (factor on every step's timeout; 8 in a dry
# run), CAMPAIGN_STEP_TIMEOUT_S (cap on every step's timeout),
# CAMPAIGN_COMPILE_S (seconds of compile budgeted per program and batch size, default 45),
# CAMPAIGN_PYTHON (the interpreter), GPU_SETUP=none (skip the wheels),
# P3_PARALLEL (1), STUDY_ARGS (default "--seeds 10 --K 8 --steps 4 --ref-pairs 200").
#
# DEVICE ETIQUETTE (also in docs/performance.md, "Device etiquette"). The device lent a
# machine about once in ten calls over four sessions, and each refused start costs 1-2 of
# a session's 30 device minutes. So:
#   1. Ask `status` first (it costs nothing). Call `run` only if it lists a kind and
#      can_start_another is true, and no none_now / paused line says otherwise.
#   2. At most 4 start attempts per session. After a refusal, wait out the cool-down that
#      it names ("again once the minutes ... have passed"), never sooner; a refusal that
#      says "no new device machine is lent at present" is final for the session.
#   3. Once a machine is warm, run the parts back to back (it goes back 30 s after a call),
#      part 1 first; give it back when done. Put the rest of the session into CPU work
#      (docs, CPU runs, tests), not into more attempts.
set -u
part=${1:-}; out=${2:-}
dry=0; [ "${3:-}" = "--dry-run" ] && dry=1
case "$part" in 1|2|3) ;; *) echo "usage: bash scripts/research/gpu/campaign.sh PART(1|2|3) OUTDIR [--dry-run]" >&2; exit 2 ;; esac
[ -n "$out" ] || { echo "usage: bash scripts/research/gpu/campaign.sh PART OUTDIR [--dry-run]" >&2; exit 2; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
T0=$(date +%s)
# a dry run compiles on a slow CPU: every step's timeout times SCALE (default 8 there)
if [ $dry = 1 ]; then BUDGET=${CAMPAIGN_BUDGET_S:-7200}; SCALE=${CAMPAIGN_TIMEOUT_SCALE:-8}
else BUDGET=${CAMPAIGN_BUDGET_S:-540}; SCALE=${CAMPAIGN_TIMEOUT_SCALE:-1}; fi
DEADLINE=$((T0 + BUDGET))
RESERVE=10                       # seconds kept for the summary after the last step
log=$out/part$part.log
summary=$out/campaign_$part.json
: > "$log"
STEPS=""                         # JSON objects of the finished steps, comma-separated

say() { echo "$*" | tee -a "$log"; }
jstr() { local s=${1//\\/\\\\}; s=${s//\"/\\\"}; printf '"%s"' "${s//$'\n'/ }"; }

write_summary() {                # rewritten after every step: a cut-off part keeps its record
  local files="" f
  for f in "$out"/*; do [ -f "$f" ] && files="$files${files:+,}$(jstr "$(basename "$f")")"; done
  cat > "$summary.tmp" <<EOF
{"part": $part, "dry_run": $([ $dry = 1 ] && echo true || echo false), "budget_s": $BUDGET,
 "started": $(jstr "$(date -u -d @$T0 +%Y-%m-%dT%H:%M:%SZ)"), "wall_s": $(( $(date +%s) - T0 )),
 "host": $(jstr "$(hostname)"), "gpu": $(jstr "$GPU_NAME"), "python": $(jstr "$PY"),
 "commit": $(jstr "$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"),
 "settings": {"CAMPAIGN_COMPILE_S": $(jstr "${COMPILE_S:-}"), "P3_PARALLEL": $(jstr "${P3_PARALLEL:-}"),
   "STUDY_ARGS": $(jstr "${STUDY_ARGS:-}"), "ONLY": $(jstr "${ONLY:-}")},
 "steps": [$STEPS],
 "files": [$files]}
EOF
  mv "$summary.tmp" "$summary"
}

record() {                       # record NAME STATUS RC SECONDS TIMEOUT NOTE FILE...
  local name=$1 status=$2 rc=$3 secs=$4 t=$5 note=$6 files="" f; shift 6
  for f in "$@"; do [ -f "$out/$f" ] && files="$files${files:+,}$(jstr "$f")"; done
  STEPS="$STEPS${STEPS:+,
  }{\"name\": $(jstr "$name"), \"status\": $(jstr "$status"), \"rc\": $rc, \"seconds\": $secs, \"timeout_s\": $t, \"note\": $(jstr "$note"), \"outputs\": [$files]}"
  say "--- [$name] $status (rc $rc, ${secs} s of ${t} s)${note:+: $note}"
  write_summary
}

wanted() { [ -z "${ONLY:-}" ] || [[ ",$ONLY," == *",$1,"* ]]; }

budget_for() {                   # budget_for WANTED_TIMEOUT [KEEP_S] -> the timeout the deadline allows
  local left=$((DEADLINE - $(date +%s) - RESERVE - ${2:-0})) t=$(( $1 * SCALE ))
  [ -n "${CAMPAIGN_STEP_TIMEOUT_S:-}" ] && [ "$CAMPAIGN_STEP_TIMEOUT_S" -lt "$t" ] && t=$CAMPAIGN_STEP_TIMEOUT_S
  [ "$t" -lt "$left" ] && echo "$t" || echo "$left"
}

filter() { grep --line-buffered -v -i -E "warp|^\s*$" ; }

# finish NAME RC START END TIMEOUT "FILES" [NOTE]: status of a finished step -> record
finish() {
  local name=$1 rc=$2 secs=$(( $4 - $3 )) t=$5 files=$6 note=${7:-} status=ok f
  { [ "$rc" = 124 ] || [ "$rc" = 137 ]; } && { status=timeout; note="${note:+$note; }stopped at its timeout"; }
  [ "$status" = ok ] && [ "$rc" != 0 ] && status=failed
  for f in $files; do [ -f "$out/$f" ] || { note="${note:+$note; }no $f"; [ "$status" = ok ] && status=failed; }; done
  record "$name" "$status" "$rc" "$secs" "$t" "$note" $files
}

# starts NAME TIMEOUT FILES: 0 if the step is to run now (sets T), else records it as skipped;
# KEEP_S (default 0) seconds before the deadline are kept for the steps after it; NEED_S
# (default 15, not scaled): the least time left that the step is started with
starts() {
  wanted "$1" || { record "$1" skipped 0 0 0 "not in ONLY" $3; return 1; }
  local left=$((DEADLINE - $(date +%s) - RESERVE)) need=${NEED_S:-15}
  if [ "$left" -lt 15 ]; then record "$1" skipped 0 0 "$left" "no time left before the deadline" $3; return 1; fi
  if [ "$left" -lt "$need" ]; then
    record "$1" skipped 0 0 "$left" "needs ${need} s, ${left} s left before the deadline; run it alone: ONLY=$1" $3
    return 1
  fi
  T=$(budget_for "$2" "${KEEP_S:-0}")
}

# step NAME TIMEOUT "FILE FILE" CMD...: run CMD under timeout (output to the log), record it
step() {
  local name=$1 want=$2 files=$3 s; shift 3
  starts "$name" "$want" "$files" || return 0
  say "=== [$name] (timeout ${T} s) $*"
  s=$(date +%s)
  timeout -s INT -k 20 "$T" "$@" 2>&1 | filter | tee -a "$log"
  finish "$name" "${PIPESTATUS[0]}" "$s" "$(date +%s)" "$T" "$files"
}

# bg_step NAME TIMEOUT "FILES" CMD...: as step, in the background beside the next bg_steps
# (each process gets GPU_MEM_FRACTION of the GPU memory); wait_bg waits for them, appends
# their output to the log and records them. For work whose wall time is not the result
# (the guards), or is reported as shared (the gradient study).
BGDIR=$(mktemp -d); BG=""
bg_step() {
  local name=$1 want=$2 files=$3 d; shift 3
  starts "$name" "$want" "$files" || return 0
  d=$BGDIR/$name; mkdir -p "$d"
  echo "$T" > "$d/t"; echo "$files" > "$d/files"; date +%s > "$d/start"
  say "=== [$name] in the background (timeout ${T} s) $*"
  ( export XLA_PYTHON_CLIENT_MEM_FRACTION=${GPU_MEM_FRACTION:-0.45}
    timeout -s INT -k 20 "$T" "$@" 2>&1 | filter > "$d/log"
    echo "${PIPESTATUS[0]}" > "$d/rc"; date +%s > "$d/end" ) &
  echo $! > "$d/pid"
  BG="$BG $name"
}
wait_bg() {
  local name d
  for name in $BG; do
    d=$BGDIR/$name
    wait "$(cat "$d/pid")"
    { echo "=== [$name] output"; cat "$d/log"; } >> "$log"
    grep -E "^\[gradient_study\]|FAILED|accuracy guard|Traceback|Error" "$d/log" | cut -c1-400
    finish "$name" "$(cat "$d/rc" 2>/dev/null || echo 1)" "$(cat "$d/start")" "$(cat "$d/end" 2>/dev/null || date +%s)" \
      "$(cat "$d/t")" "$(cat "$d/files")" "side by side"
  done
  BG=""
}

# --- part 2: moved to the portfolio runbook (no setup, no GPU work) --------------------------
if [ "$part" = 2 ]; then
  PY=""; GPU_NAME=""
  say "campaign part 2 has moved: the time to a human-like gait is measured by scripts/research/gpu/portfolio.sh"
  record time_to_gait moved 0 0 0 "replaced by scripts/research/gpu/portfolio.sh" > /dev/null   # to the log
  rm -rf "$BGDIR"
  write_summary                  # again, so that its file list holds campaign_2.json itself
  exit 0
fi

# --- environment ---------------------------------------------------------------------------
GPU_NAME=""
if [ $dry = 1 ]; then
  PY=${CAMPAIGN_PYTHON:-$([ -x .venv/bin/python ] && echo .venv/bin/python || echo python3)}
  export JAX_PLATFORMS=cpu MUJOCO_GL=disable PYTHONUNBUFFERED=1
  export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
  GPU_NAME="none (dry run on the CPU)"
else
  PY=${CAMPAIGN_PYTHON:-python3}
  if [ "${GPU_SETUP:-gpu}" != none ]; then
    s=$(date +%s)
    say "=== [setup] source scripts/research/gpu_setup.sh"
    if source scripts/research/gpu_setup.sh >> "$log" 2>&1; then
      record setup ok 0 $(( $(date +%s) - s )) 0 ""
    else
      record setup failed 1 $(( $(date +%s) - s )) 0 "scripts/research/gpu_setup.sh failed (are the wheels carried: carry [\".wheels\"]?)"
      exit 1
    fi
  else
    export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1 MUJOCO_GL=disable
  fi
  export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jax_cache}
  GPU_NAME=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -n 1)
fi
# the settings of parts 1 and 3 (recorded in campaign_PART.json)
COMPILE_S=${CAMPAIGN_COMPILE_S:-45}; P3_PARALLEL=${P3_PARALLEL:-1}
STUDY_ARGS=${STUDY_ARGS:---seeds 10 --K 8 --steps 4 --ref-pairs 200}
export GRADIENT_STUDY_CACHE=${GRADIENT_STUDY_CACHE:-/tmp/gradient_study_cache}   # never under OUTDIR
say "campaign part $part -> $out (dry run $dry, budget $BUDGET s, python $PY, gpu ${GPU_NAME:-?})"
write_summary
B="$PY -m mjxgait.bench"

# --- part 1: profile and guard -------------------------------------------------------------
if [ "$part" = 1 ]; then
  if [ $dry = 1 ]; then
    HW="--batch 4 --steps 20 --reps 1 --c-batch 4 --c-closed-batch 4 --c-closed-duration 0.02"; DF=$HW
    ST="--batch 4 --stage-batch 4 --stage-steps 5 --reps 1"; G="--guard 4 --guard-duration 0.2"
  else
    # the closed-loop C peer is per-core CPU work: its sim-s/s hardly depends on the batch
    # once each core has a few dozen candidates (2-core CPU: 110 sim-s/s at 256, 121 at
    # 1,024, 0.2 s each), so 1,024 x 0.2 s gives the figure in about a second
    CC="--c-batch 4096 --c-closed-batch 1024 --c-closed-duration 0.2"
    HW="--batch 4096,16384 --steps 1000 --reps 1 $CC"; DF="--batch 16384 --steps 1000 --reps 1 $CC"
    ST="--batch 16384 --stage-batch 16384 --stage-steps 300 --reps 2"; G="--guard 64 --guard-duration 2.0"
  fi
  C=$COMPILE_S
  # timeouts from the costs: ~20 s start-up (imports, model), C s of compile per program and
  # batch size, the timed rollouts, the open-loop C peer (~20 s) and the closed-loop one (~15 s)
  # shellcheck disable=SC2086
  step bench_human_walk $((20 + 2 * C + 10 + 20 + 15)) bench_human_walk.json $B --config human_walk $HW \
      --json "$out/bench_human_walk.json"
  # the two guards side by side (their compiles overlap on the host cores; no timing is
  # reported): two programs each (the fast run and the fine reference) and the fine rollout
  # shellcheck disable=SC2086
  bg_step guard_1ms $((20 + 2 * C + 20)) guard_human_walk_1ms.json $B --config human_walk --skip-mjx --reps 1 $G \
      --json "$out/guard_human_walk_1ms.json"
  # shellcheck disable=SC2086
  bg_step guard_2ms $((20 + 2 * C + 20)) guard_human_walk_2ms.json $B --config human_walk --skip-mjx --reps 1 $G \
      --set sim.timestep=0.002 --set sim.control_dt=0.002 --json "$out/guard_human_walk_2ms.json"
  wait_bg
  # shellcheck disable=SC2086
  step bench_default $((20 + C + 10 + 20 + 15)) bench_default.json $B $DF --json "$out/bench_default.json"
  # about 40 programs (the warm-up rollout, the pipeline replay, 22 timed ones): an estimated
  # ~300 s on the H200, more than is left after the steps above, so it starts only with
  # 240 s left (a full part-1 call most likely skips it: run it alone, ONLY=stages_human_walk)
  NEED_S=240
  # shellcheck disable=SC2086
  step stages_human_walk 450 stages_human_walk.json $B --config human_walk --skip-mjx --profile-stages $ST \
      --json "$out/stages_human_walk.json"
  NEED_S=15
fi

# --- part 3: the gradient study cells ---------------------------------------------------------
if [ "$part" = 3 ]; then
  GS=scripts/research/gradient_study.py
  if [ $dry = 1 ]; then      # the --smoke cells take the same code paths at tiny sizes
    CPG=(--smoke --seeds 2 --cells "human_walk@1s+soft+ms->1.5s"); SJ=(--smoke --seeds 2 --cells single_joint@0.5s)
  else
    # shellcheck disable=SC2206
    args=($STUDY_ARGS)
    CPG=("${args[@]}" --cells human_walk_cpg@1s,human_walk_cpg@2s,human_walk_cpg@5s)
    SJ=("${args[@]}" --cells single_joint@2s)
  fi
  if [ "$P3_PARALLEL" = 1 ]; then        # side by side; each to the deadline
    KEEP_S=40                            # for the table
    bg_step grad_cpg 600 gradient_cpg.json $PY $GS --out "$out/gradient_cpg.json" "${CPG[@]}"
    bg_step grad_sj 600 gradient_single_joint.json $PY $GS --out "$out/gradient_single_joint.json" "${SJ[@]}"
    KEEP_S=0
    wait_bg
  else
    step grad_cpg 330 gradient_cpg.json $PY $GS --out "$out/gradient_cpg.json" "${CPG[@]}"
    step grad_sj 600 gradient_single_joint.json $PY $GS --out "$out/gradient_single_joint.json" "${SJ[@]}"
  fi
  tabs=()
  for f in gradient_cpg.json gradient_single_joint.json; do [ -f "$out/$f" ] && tabs+=("$out/$f"); done
  if [ ${#tabs[@]} -gt 0 ]; then
    step table 30 gradient_table.md bash -c '"$0" scripts/research/gradient_table.py "$@" > "'"$out"'/gradient_table.md"' "$PY" "${tabs[@]}"
  else
    record table skipped 0 0 0 "no study JSON to tabulate"
  fi
fi

rm -rf "$BGDIR"
n=$(find "$out" -type f | wc -l)
[ "$n" -gt 8 ] && say "WARNING: $n files under $out; the device returns at most 8"
say "campaign part $part done in $(( $(date +%s) - T0 )) s: $summary"
write_summary
cat "$summary"
