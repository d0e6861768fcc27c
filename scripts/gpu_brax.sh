#!/usr/bin/env bash
# Barkour vb joystick locomotion on one GPU (issue 8, paper Sec. 5.1), resumable in calls of
# under 10 minutes:
#   1. heuristic-reward PPO               -> $WORK/heuristic/checkpoint.pkl
#   2. 50 trot-expert rollouts from it     -> $WORK/experts.h5
#      grounding + filtering of the GPT-5.6 and Qwen banks with the paper's presets
#                                          -> $WORK/locomotion_{gpt,qwen}.json (+ reports)
#   3. Video2STL PPO with the GPT-5.6 bank -> $WORK/locomotion_gpt/checkpoint.pkl (and Qwen's
#      with BANKS="gpt qwen")
#      (the STL term's share of the env step time measured first)
#   4. the paper's evaluation of both      -> results/brax/barkour_joystick/<method>.{json,md}
#                                             <method>_params.pkl, comparison.png, videos
# Each finished step leaves a marker in $WORK and is skipped on the next call; a training step
# stops at the checkpoint after its time budget and continues on the next call. At the end of
# every call everything small is packed into $OUT/brax_gpu.tar.gz (results, checkpoints,
# grounded banks, reports, experts, TensorBoard logs, logs); unpack it in the repository root
# to get results/brax/barkour_joystick/ and runs/gpu_brax/ back. On a fresh machine, carry
# runs/gpu_brax (from an earlier tarball) to resume.
#
# Environment: MENAGERIE_ROOT (default ./.menagerie, holding google_barkour_vb/),
# WORK (runs/gpu_brax), HEURISTIC_STEPS / STL_STEPS (env steps, default 60M each),
# TRAIN_SECONDS (budget of one training step per call, default 240), CALL_SECONDS (stop
# starting new steps after this many seconds of the call, default 550), STL_BACKEND (jax),
# BACKEND_BENCH (1: time the jax and callback STL backends inside PPO first, step 2b),
# BANKS (the banks trained with the STL reward, "gpt" by default, "gpt qwen" for both, "" for
# none, e.g. to run only the backend bench or the ablation), ABLATION
# (1: also train the GPT-5.6 reward without its specification term, `--spec-weight 0`, and
# with it, both from scratch for ABLATION_STEPS env steps (default STL_STEPS): a matched pair), EVAL
# (0: stop after training and evaluate elsewhere, e.g. on a CPU that has imageio for the videos),
# MODEL (barkour; "quadruped" = the project's small model, for a CPU smoke run) and extra
# arguments TRAIN_ARGS / EXPERT_ARGS / EVAL_ARGS (e.g. tiny sizes for that smoke run).
# Install there (wheels from ../shared/tools/gpu-wheels.sh brax py h5; carry .gpu/brax .gpu/py .gpu/h5
# .menagerie python/video2stl/_core.abi3.so; the py and brax groups both hold tensorboardX, so
# leave one out):
#   python3 -m pip install -q --no-deps --no-index --target /tmp/site .gpu/brax/*.whl \
#     $(ls .gpu/py/*.whl | grep -v tensorboardx) .gpu/h5/*.whl; export PYTHONPATH=$PWD/python:/tmp/site
set -uo pipefail

OUT=${OUT:-out}
WORK=${WORK:-runs/gpu_brax}
RESULTS=${RESULTS:-results/brax/barkour_joystick}
HEURISTIC_STEPS=${HEURISTIC_STEPS:-60000000}
STL_STEPS=${STL_STEPS:-60000000}
TRAIN_SECONDS=${TRAIN_SECONDS:-240}
CALL_SECONDS=${CALL_SECONDS:-550}
STL_BACKEND=${STL_BACKEND:-jax}
BANKS=${BANKS-gpt}
MODEL=${MODEL:-barkour}
read -r -a TRAIN_EXTRA <<< "${TRAIN_ARGS:-}"
read -r -a EXPERT_EXTRA <<< "${EXPERT_ARGS:-}"
read -r -a EVAL_EXTRA <<< "${EVAL_ARGS:-}"
export MENAGERIE_ROOT=${MENAGERIE_ROOT:-$PWD/.menagerie}
export MUJOCO_GL=${MUJOCO_GL:-egl}
case $WORK in /*) cache=$WORK/xla_cache ;; *) cache=$PWD/$WORK/xla_cache ;; esac
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$cache}
export PYTHONUNBUFFERED=1
mkdir -p "$OUT" "$WORK" "$RESULTS"
LOG="$WORK/gpu_brax.log"
START=$SECONDS
V2S=(python3 -c 'import sys; from video2stl.cli import main; sys.exit(main(sys.argv[1:]))')

log() { echo "[gpu_brax $(date -u +%H:%M:%S) +$((SECONDS - START))s] $*" | tee -a "$LOG"; }
left() { echo $((CALL_SECONDS - (SECONDS - START))); }
pack() {
  cp "$LOG" "$OUT/gpu_brax.log" 2>/dev/null
  tar -czf "$OUT/brax_gpu.tar.gz" --exclude='xla_cache' "$RESULTS" "$WORK" 2>/dev/null
  for f in "$RESULTS"/*.json; do [ -f "$f" ] && cp "$f" "$OUT/"; done
  log "packed $(du -h "$OUT/brax_gpu.tar.gz" | cut -f1) into $OUT/brax_gpu.tar.gz"
}
trap pack EXIT
run() { log "\$ $*"; "$@" 2>&1 | tee -a "$LOG"; return "${PIPESTATUS[0]}"; }

python3 -c "import video2stl._core, jax, brax, mujoco.mjx; print('jax', jax.__version__, jax.devices())" \
  2>&1 | tee -a "$LOG" || { log "video2stl (with its Rust extension), jax, brax or mujoco-mjx is missing"; exit 2; }
[ "$MODEL" != barkour ] || [ -f "$MENAGERIE_ROOT/google_barkour_vb/scene_mjx.xml" ] || {
  log "Barkour vb not found under MENAGERIE_ROOT=$MENAGERIE_ROOT (carry .menagerie)"; exit 2; }

# train NAME STEPS [extra train args...]: one budgeted training call; returns 0 when the run
# is finished, 1 when it paused at a checkpoint (run the script again), 2 when it failed.
train() {
  local name=$1 steps=$2; shift 2
  [ -f "$WORK/$name/FINISHED" ] && return 0
  local budget=$(( $(left) - 90 ))
  [ "$budget" -gt "$TRAIN_SECONDS" ] && budget=$TRAIN_SECONDS
  if [ "$budget" -lt 60 ]; then log "no time left for $name this call; run again"; return 1; fi
  run "${V2S[@]}" brax train --model "$MODEL" --run-dir "$WORK/$name" --num-timesteps "$steps" \
    --checkpoint-every 10000000 --max-seconds "$budget" "$@" "${TRAIN_EXTRA[@]}" || return 2
  python3 -c "import json,sys; sys.exit(0 if json.load(open('$WORK/$name/progress.json'))['finished'] else 1)" \
    && touch "$WORK/$name/FINISHED" && return 0
  log "$name paused at its checkpoint; run this script again to continue"
  return 1
}

# 1. heuristic PPO
train heuristic "$HEURISTIC_STEPS" --reward heuristic
rc=$?; [ "$rc" -eq 0 ] || exit $((rc - 1))

# 2. experts, grounding and filtering (GPT-5.6 and Qwen presets, trot mode tables)
if [ ! -f "$WORK/GROUNDED" ]; then
  [ -f "$WORK/experts.h5" ] || run "${V2S[@]}" brax experts --model "$MODEL" \
    --checkpoint "$WORK/heuristic/checkpoint.pkl" -o "$WORK/experts.h5" "${EXPERT_EXTRA[@]}" \
    || exit 1
  for bank in gpt qwen; do
    run "${V2S[@]}" ground "locomotion_$bank" "$WORK/experts.h5" --preset "$bank" \
      -o "$WORK/locomotion_$bank.json" || exit 1
    run "${V2S[@]}" filter "$WORK/locomotion_$bank.json" "$WORK/experts.h5" || exit 1
    if python3 -c "import matplotlib" 2>/dev/null; then
      run "${V2S[@]}" report "$WORK/locomotion_$bank.json" "$WORK/experts.h5" \
        -o "$WORK/report_$bank" || exit 1
    else log "matplotlib is not installed here: report_$bank left for a machine that has it"; fi
  done
  touch "$WORK/GROUNDED"
fi

# 2b. with BACKEND_BENCH=1: the two STL reward backends inside PPO (issue 8). The same short
#     GPT-5.6 run from scratch with each backend, in chunks of BENCH_CHUNK env steps; the last
#     chunk's Brax training env-steps/s (compilation falls in the first) is the comparison,
#     written to $WORK/backend_bench.json.
if [ "${BACKEND_BENCH:-0}" = 1 ] && [ ! -f "$WORK/backend_bench.json" ]; then
  chunk=${BENCH_CHUNK:-3000000}
  for backend in jax callback; do
    train "bench_$backend" $((3 * chunk)) --reward stl --bank "$WORK/locomotion_gpt.json" \
      --stl-backend "$backend" --checkpoint-every "$chunk"
    rc=$?; [ "$rc" -eq 0 ] || exit $((rc - 1))
  done
  python3 - "$WORK" <<'PY' 2>&1 | tee -a "$LOG"
import json, sys
from video2stl.spec.atomic_io import write_json_atomic
work = sys.argv[1]
rows = {}
for backend in ("jax", "callback"):
    run = json.load(open(f"{work}/bench_{backend}/progress.json"))["runs"][-1]
    rows[backend] = {"env_steps": run["env_steps"], "seconds": run["seconds"],
                     "machine": run["machine"], "chunk_env_steps_per_second":
                     run["brax_env_steps_per_second"]}
write_json_atomic(f"{work}/backend_bench.json", rows)
print(json.dumps(rows))
PY
fi

# 3. Video2STL PPO with each bank of $BANKS (default: the GPT-5.6 bank)
for bank in $BANKS; do
  share=()
  [ -f "$WORK/locomotion_$bank/stl_step_share.json" ] || share=(--measure-stl-share --share-envs 8192)
  train "locomotion_$bank" "$STL_STEPS" --reward stl --bank "$WORK/locomotion_$bank.json" \
    --stl-backend "$STL_BACKEND" "${share[@]}"
  rc=$?; [ "$rc" -eq 0 ] || exit $((rc - 1))
done

# 3b. with ABLATION=1: the GPT-5.6 bank's reward without its specification term (w_spec = 0:
#     safety, effort, tracking and action rate alone) and the full reward, both from scratch with
#     the same seed, settings and budget, to show what the specification teaches
ablation=()
if [ "${ABLATION:-0}" = 1 ]; then
  for variant in nospec full; do
    weight=(); [ "$variant" = nospec ] && weight=(--spec-weight 0)
    train "locomotion_gpt_$variant" "${ABLATION_STEPS:-$STL_STEPS}" --reward stl \
      --bank "$WORK/locomotion_gpt.json" --stl-backend "$STL_BACKEND" "${weight[@]}"
    rc=$?; [ "$rc" -eq 0 ] || exit $((rc - 1))
    ablation+=("locomotion_gpt_$variant")
  done
fi

# 4. evaluation (paper protocol) with a short video each
[ "${EVAL:-1}" = 1 ] || { log "training done; evaluation left for another machine (EVAL=0)"; exit 0; }
for method in heuristic $(for bank in $BANKS; do echo "locomotion_$bank"; done) "${ablation[@]}"; do
  [ -f "$WORK/EVAL_$method" ] && continue
  if [ "$(left)" -lt 100 ]; then log "no time left to evaluate $method; run again"; exit 0; fi
  video=(--video "$RESULTS/$method.mp4" --video-velocity 1.6)
  python3 -c "import imageio" 2>/dev/null || { video=(); log "imageio is not installed here: no video"; }
  run "${V2S[@]}" brax eval --model "$MODEL" --checkpoint "$WORK/$method/checkpoint.pkl" \
    --method "$method" --out "$RESULTS" "${video[@]}" "${EVAL_EXTRA[@]}" || exit 1
  touch "$WORK/EVAL_$method"
done
log "all steps done"
