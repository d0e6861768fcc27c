#!/usr/bin/env bash
# ManiSkill3 PPO on the GPU machine (issue 7, paper Sec. 5.2): CPU physics over the machine's
# cores, the networks on the GPU. Resumable in calls of under 10 minutes.
#
#   bash scripts/gpu_maniskill.sh TASK [METHOD=BANK ...]
#
# METHOD is `native` (ManiSkill's normalized_dense reward) or `stl=PATH` (the grounded bank at
# PATH, two-timescale STL reward). Runs live in $RUNS (runs/maniskill); every call packs the
# runs and results into $OUT/maniskill_gpu.tar.gz (unpack in the repository root; carry
# runs/maniskill to a fresh machine to resume). Wheels: `bash ../shared/tools/gpu-wheels.sh sim
# py v2s` (or carry python/video2stl/_core.abi3.so built here) here; carry .gpu/sim .gpu/py .gpu/v2s .gl.
#
# Environment: CALL_SECONDS (stop starting work after this many seconds, default 540),
# TRAIN_SECONDS (budget of one training run per call, default 230), WORKERS (env processes,
# default: all cores), BENCH=1 to measure env-steps/s at 8/16/32 workers first, TRAIN_ARGS (more
# `maniskill train` arguments, e.g. "--num-envs 128 --num-steps 50 --seed 1").
set -uo pipefail
TASK=${1:?task}; shift
OUT=${OUT:-out}
RUNS=${RUNS:-runs/maniskill}
CALL_SECONDS=${CALL_SECONDS:-540}
TRAIN_SECONDS=${TRAIN_SECONDS:-230}
WORKERS=${WORKERS:-$(nproc)}
read -r -a TRAIN_EXTRA <<< "${TRAIN_ARGS:-}"
START=$SECONDS
export PYTHONUNBUFFERED=1
mkdir -p "$OUT" "$RUNS"
LOG="$OUT/maniskill_gpu.log"
log() { echo "[gpu_maniskill $(date -u +%H:%M:%S) +$((SECONDS - START))s] $*" | tee -a "$LOG"; }
pack() {
  tar -czf "$OUT/maniskill_gpu.tar.gz" "$RUNS" results/maniskill 2>/dev/null
  log "packed $(du -h "$OUT/maniskill_gpu.tar.gz" | cut -f1)"
}
trap pack EXIT

if [ -d .gpu/sim ] && [ ! -d /tmp/site/mani_skill ]; then
  python3 -m pip install -q --no-deps --no-index --target /tmp/site .gpu/sim/*.whl .gpu/py/*.whl \
    $(ls .gpu/v2s/*.whl 2>/dev/null) 2>&1 | tail -2
fi
# The slimmed mani-skill wheel leaves out the 21 MB visual mesh of the Panda's wrist camera,
# which SAPIEN opens when it loads the robot: a box of the camera's size (99 x 23 x 20 mm) stands
# in for it. It is visual only; these runs observe state, not pixels.
mesh=/tmp/site/mani_skill/assets/robots/panda/realsense2_description/meshes/d415.stl
if [ -d /tmp/site/mani_skill ] && [ ! -f "$mesh" ]; then
  mkdir -p "$(dirname "$mesh")"
  PYTHONPATH=/tmp/site python3 -c "import sys, trimesh
trimesh.creation.box(extents=(0.099, 0.023, 0.020)).export(sys.argv[1])" "$mesh"
fi
if [ -d .gl ]; then for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
[ -f python/video2stl/_core.abi3.so ] || cp /tmp/site/video2stl/_core.abi3.so python/video2stl/
export PYTHONPATH=$PWD/python:/tmp/site:$PWD/.gpu/sim/stub
# NVIDIA's own manifest names libGLX_nvidia, which gives no vkCreateInstance without a display;
# the same driver's EGL library does, headless.
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -f "$icd" ] && [ -f /usr/local/nvidia/lib64/libEGL_nvidia.so.0 ]; then
  sed 's#"library_path" *: *"[^"]*"#"library_path": "/usr/local/nvidia/lib64/libEGL_nvidia.so.0"#' \
    "$icd" > /tmp/nvidia_egl_icd.json
  export VK_DRIVER_FILES=/tmp/nvidia_egl_icd.json
fi
V2S=(python3 -c 'import argparse, sys
from video2stl.maniskill import cli
p = argparse.ArgumentParser(prog="video2stl")
cli.register(p.add_subparsers(dest="command", required=True))
a = p.parse_args(sys.argv[1:])
sys.exit(a.func(a))')
left() { echo $((CALL_SECONDS - (SECONDS - START))); }

python3 -c "import torch, mani_skill, video2stl._core; print('torch', torch.__version__, torch.cuda.is_available())" \
  2>&1 | tee -a "$LOG" || exit 2
probe() {
  python3 -c "import gymnasium as gym, mani_skill.envs
from video2stl.maniskill.tasks import task_spec
env = gym.make(task_spec('$TASK').env_id, obs_mode='state', sim_backend='physx_cpu')
env.reset(seed=0); env.close(); print('sapien ok')" 2>&1 | tail -3 | tee -a "$LOG"
  return "${PIPESTATUS[0]}"
}
if ! probe; then
  log "SAPIEN failed with VK_DRIVER_FILES=${VK_DRIVER_FILES:-unset}; retrying with the default loader"
  unset VK_DRIVER_FILES
  probe || { log "SAPIEN cannot start here"; exit 2; }
fi
nvidia-smi --query-gpu=name --format=csv,noheader 2>&1 | tee -a "$LOG"
echo "cores $(nproc)" | tee -a "$LOG"

if [ "${BENCH:-0}" = 1 ]; then
  python3 scripts/bench_maniskill_vector_env.py --task "$TASK" --num-envs 256 --workers 8 16 32 \
    --seconds 8 --no-grasp-flag --out "$OUT/bench_vector_env.json" 2>&1 | tee -a "$LOG"
fi

for spec in "$@"; do
  method=${spec%%=*}
  budget=$(( $(left) - 60 ))
  [ "$budget" -gt "$TRAIN_SECONDS" ] && budget=$TRAIN_SECONDS
  if [ "$budget" -lt 60 ]; then log "no time left for $method this call; run again"; continue; fi
  if [ "$method" = native ]; then args=(--reward native)
  else args=(--reward stl --bank "${spec#*=}" --method "$method"); fi
  log "train $TASK $method for at most ${budget}s"
  "${V2S[@]}" maniskill train "$TASK" "${args[@]}" --num-workers "$WORKERS" --out "$RUNS" \
    --resume auto --max-wall-seconds "$budget" --no-video "${TRAIN_EXTRA[@]}" 2>&1 | tee -a "$LOG"
done
